//! Just enough HTTP/1.1 for the operator page: one request per connection (`Connection:
//! close`), bounded header and body sizes, timeouts on both directions, and a deadline for the
//! whole request (a client sending a byte a second cannot hold a connection for long).
//! Repeated `Content-Length` or `Host` headers are refused (400): which one a proxy in front
//! would believe is anyone's guess.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// Largest request head (request line + headers) accepted.
const MAX_HEAD: usize = 16 * 1024;
/// Largest request body accepted (a `POST /api/set` is a few lines).
pub const MAX_BODY: usize = 64 * 1024;
/// A client that sends or reads nothing for this long is dropped.
pub const IO_TIMEOUT: Duration = Duration::from_secs(5);
/// The whole request (line, headers and body) must have arrived within this long (408).
pub const REQUEST_DEADLINE: Duration = Duration::from_secs(5);

/// A stream whose reads end at a deadline: each read waits at most until then.
struct Deadline<'a> {
    stream: &'a TcpStream,
    until: Instant,
}

impl Read for Deadline<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let left = self.until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                "request deadline passed",
            ));
        }
        self.stream.set_read_timeout(Some(left.min(IO_TIMEOUT)))?;
        let mut s = self.stream;
        s.read(buf)
    }
}

/// The status and text for a failed read: 408 once the deadline or the idle timeout passed.
fn read_error(what: &str, e: std::io::Error) -> BadRequest {
    match e.kind() {
        std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock => BadRequest(
            408,
            format!(
                "{what}: the request did not arrive within {} s",
                REQUEST_DEADLINE.as_secs()
            ),
        ),
        _ => BadRequest(400, format!("{what}: {e}")),
    }
}

/// One parsed request.
#[derive(Debug, Default)]
pub struct Request {
    pub method: String,
    /// The path without the query.
    pub path: String,
    pub query: String,
    /// Header names lower-cased.
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Request {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }
}

/// A request that could not be read: the status to answer with and why.
#[derive(Debug)]
pub struct BadRequest(pub u16, pub String);

/// Read one request from `stream` (timeouts and the deadline set here).
pub fn read_request(stream: &TcpStream) -> Result<Request, BadRequest> {
    let _ = stream.set_write_timeout(Some(IO_TIMEOUT));
    parse_request(Deadline {
        stream,
        until: Instant::now() + REQUEST_DEADLINE,
    })
}

/// Parse one request from `reader` (a connection, or the bytes a fuzzer makes), reading at
/// most the largest head and body accepted.
pub fn parse_request(reader: impl Read) -> Result<Request, BadRequest> {
    let mut r = BufReader::new(reader.take((MAX_HEAD + MAX_BODY) as u64));
    let mut line = String::new();
    let mut head = 0;
    let mut next_line = |r: &mut BufReader<_>, line: &mut String| -> Result<(), BadRequest> {
        line.clear();
        let n = r
            .read_line(line)
            .map_err(|e| read_error("reading the request", e))?;
        head += n;
        if n == 0 {
            return Err(BadRequest(
                400,
                "connection closed in the request head".into(),
            ));
        }
        if head > MAX_HEAD {
            return Err(BadRequest(431, "request head too large".into()));
        }
        Ok(())
    };
    next_line(&mut r, &mut line)?;
    let mut parts = line.split_whitespace();
    let (Some(method), Some(target), Some(version)) = (parts.next(), parts.next(), parts.next())
    else {
        return Err(BadRequest(
            400,
            format!("bad request line `{}`", line.trim()),
        ));
    };
    if !version.starts_with("HTTP/1.") {
        return Err(BadRequest(505, format!("unsupported version {version}")));
    }
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    let mut req = Request {
        method: method.to_string(),
        path: path.to_string(),
        query: query.to_string(),
        ..Default::default()
    };
    loop {
        next_line(&mut r, &mut line)?;
        let l = line.trim_end_matches(['\r', '\n']);
        if l.is_empty() {
            break;
        }
        let Some((k, v)) = l.split_once(':') else {
            return Err(BadRequest(400, format!("bad header line `{l}`")));
        };
        req.headers
            .push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
    }
    for once in ["content-length", "host"] {
        if req.headers.iter().filter(|(k, _)| k == once).count() > 1 {
            return Err(BadRequest(400, format!("more than one {once} header")));
        }
    }
    if let Some(len) = req.header("content-length") {
        let len: usize = len
            .parse()
            .map_err(|_| BadRequest(400, format!("bad Content-Length `{len}`")))?;
        if len > MAX_BODY {
            return Err(BadRequest(
                413,
                format!("body of {len} bytes is over {MAX_BODY}"),
            ));
        }
        req.body = vec![0; len];
        r.read_exact(&mut req.body)
            .map_err(|e| read_error("reading the body", e))?;
    } else if req.header("transfer-encoding").is_some() {
        return Err(BadRequest(411, "send a Content-Length".into()));
    }
    Ok(req)
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        421 => "Misdirected Request",
        409 => "Conflict",
        411 => "Length Required",
        413 => "Payload Too Large",
        431 => "Request Header Fields Too Large",
        503 => "Service Unavailable",
        504 => "Gateway Timeout",
        505 => "HTTP Version Not Supported",
        _ => "Error",
    }
}

/// Write a whole response and close (errors: the client went away; nothing to do).
pub fn respond(
    mut stream: &TcpStream,
    status: u16,
    content_type: &str,
    extra_headers: &[(&str, String)],
    body: &[u8],
) {
    let mut head = format!(
        "HTTP/1.1 {status} {}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n",
        reason(status),
        body.len()
    );
    for (k, v) in extra_headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    let _ = stream
        .write_all(head.as_bytes())
        .and_then(|_| stream.write_all(body))
        .and_then(|_| stream.flush());
    let _ = stream.shutdown(std::net::Shutdown::Both);
}

/// A JSON response.
pub fn respond_json(stream: &TcpStream, status: u16, v: &serde_json::Value) {
    respond(
        stream,
        status,
        "application/json",
        &[],
        v.to_string().as_bytes(),
    );
}

/// The value of `name` in a query string (`a=1&b=2`), percent-decoded.
pub fn query_param(query: &str, name: &str) -> Option<String> {
    query.split('&').find_map(|kv| {
        let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
        (k == name).then(|| percent_decode(v))
    })
}

fn percent_decode(s: &str) -> String {
    let hex = |c: u8| (c as char).to_digit(16).map(|d| d as u8);
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match (
            b[i],
            b.get(i + 1).copied().and_then(hex),
            b.get(i + 2).copied().and_then(hex),
        ) {
            (b'+', ..) => out.push(b' '),
            (b'%', Some(h), Some(l)) => {
                out.push(h * 16 + l);
                i += 2;
            }
            (c, ..) => out.push(c),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_params_are_decoded() {
        assert_eq!(
            query_param("a=1&key=segment.voxel_leaf%3D0.004+x", "key").as_deref(),
            Some("segment.voxel_leaf=0.004 x")
        );
        assert_eq!(query_param("a=1", "b"), None);
        assert_eq!(query_param("a=%zz%4", "a").as_deref(), Some("%zz%4"));
    }
}
