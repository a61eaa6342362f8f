//! Just enough HTTP/1.1 for the operator page: one request per connection (`Connection:
//! close`), bounded header and body sizes, timeouts on both directions, and a deadline for the
//! whole request (a client sending a byte a second cannot hold a connection for long).
//! Strict where leniency lets a proxy in front and this server read one request two ways:
//! HTTP/1.0 and 1.1 only (505), a header name is a token right before its colon, a
//! `Content-Length` is digits only, `Transfer-Encoding` is refused (with a `Content-Length`
//! too: 400; alone: 411), and a repeated `Content-Length`, `Host`, `Transfer-Encoding`,
//! `Origin` or `X-Xtiond` header is refused (400).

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
    let (method, target) = request_line(line.trim_end_matches(['\r', '\n']))?;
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
        req.headers.push(header_line(l)?);
    }
    for once in [
        "content-length",
        "host",
        "transfer-encoding",
        "origin",
        "x-xtiond",
    ] {
        if req.headers.iter().filter(|(k, _)| k == once).count() > 1 {
            return Err(BadRequest(400, format!("more than one {once} header")));
        }
    }
    match (
        req.header("content-length"),
        req.header("transfer-encoding"),
    ) {
        // Which of the two a proxy in front believed is anyone's guess (request smuggling).
        (Some(_), Some(_)) => Err(BadRequest(
            400,
            "both Transfer-Encoding and Content-Length: send a Content-Length only".into(),
        )),
        (None, Some(_)) => Err(BadRequest(411, "send a Content-Length".into())),
        (Some(len), None) => {
            // Digits only: no sign, no spaces, no hex (`+23`, `0x17`, `1e3`).
            let n = (!len.is_empty() && len.len() <= 19 && len.bytes().all(|b| b.is_ascii_digit()))
                .then(|| len.parse::<usize>().ok())
                .flatten()
                .ok_or_else(|| {
                    BadRequest(400, format!("bad Content-Length `{}`", len.escape_debug()))
                })?;
            if n > MAX_BODY {
                return Err(BadRequest(
                    413,
                    format!("body of {n} bytes is over {MAX_BODY}"),
                ));
            }
            req.body = vec![0; n];
            r.read_exact(&mut req.body)
                .map_err(|e| read_error("reading the body", e))?;
            Ok(req)
        }
        (None, None) => Ok(req),
    }
}

/// A token (RFC 9110 5.6.2): a method or a header name.
fn is_token(s: &str) -> bool {
    !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"!#$%&'*+-.^_`|~".contains(&b))
}

/// `METHOD SP TARGET SP HTTP/1.x`, single spaces, HTTP/1.0 or HTTP/1.1 only.
fn request_line(l: &str) -> Result<(&str, &str), BadRequest> {
    let bad = || BadRequest(400, format!("bad request line `{}`", l.escape_debug()));
    let mut parts = l.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(bad());
    };
    if !is_token(method) || target.is_empty() || target.bytes().any(|b| b <= b' ' || b == 0x7f) {
        return Err(bad());
    }
    match version {
        "HTTP/1.1" | "HTTP/1.0" => Ok((method, target)),
        v if v.starts_with("HTTP/") => Err(BadRequest(
            505,
            format!(
                "unsupported version {} (HTTP/1.1 or HTTP/1.0)",
                v.escape_debug()
            ),
        )),
        _ => Err(bad()),
    }
}

/// `Name: value`: the name a token right before the colon (`X-Xtiond : 1` is refused, as
/// RFC 9112 5.1 says), no folded lines, no control characters in the value; the name
/// lower-cased, the value without the spaces around it.
fn header_line(l: &str) -> Result<(String, String), BadRequest> {
    let bad = |why: &str| {
        BadRequest(
            400,
            format!("bad header line `{}`: {why}", l.escape_debug()),
        )
    };
    if l.starts_with([' ', '\t']) {
        return Err(bad("a folded line (obsolete line folding is not accepted)"));
    }
    let Some((k, v)) = l.split_once(':') else {
        return Err(bad("no colon"));
    };
    if !is_token(k) {
        return Err(bad("the name must be a token right before the colon"));
    }
    let v = v.trim_matches([' ', '\t']);
    if v.bytes().any(|b| (b < b' ' && b != b'\t') || b == 0x7f) {
        return Err(bad("a control character in the value"));
    }
    Ok((k.to_ascii_lowercase(), v.to_string()))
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

    fn parse(head: &str) -> Result<Request, BadRequest> {
        parse_request(head.as_bytes())
    }

    fn status(head: &str) -> u16 {
        match parse(head) {
            Ok(_) => 200,
            Err(BadRequest(s, _)) => s,
        }
    }

    #[test]
    fn requests_another_parser_could_read_otherwise_are_refused() {
        let ok = "POST /api/set HTTP/1.1\r\nHost: 127.0.0.1:8080\r\nX-Xtiond: 1\r\n\
                  Content-Length: 3\r\n\r\na=1";
        let r = parse(ok).unwrap();
        assert_eq!(
            (r.header("x-xtiond"), r.body.as_slice()),
            (Some("1"), &b"a=1"[..])
        );
        assert_eq!(status("GET / HTTP/1.0\r\nHost: h\r\n\r\n"), 200);
        let cases = [
            // Whitespace between the name and the colon.
            (
                "POST /api/set HTTP/1.1\r\nX-Xtiond : 1\r\nContent-Length: 0\r\n\r\n",
                400,
            ),
            ("GET / HTTP/1.1\r\nHost\t: h\r\n\r\n", 400),
            // A sign, spaces inside, hex, empty.
            ("POST / HTTP/1.1\r\nContent-Length: +3\r\n\r\na=1", 400),
            ("POST / HTTP/1.1\r\nContent-Length: 3 3\r\n\r\na=1", 400),
            ("POST / HTTP/1.1\r\nContent-Length: 0x3\r\n\r\na=1", 400),
            ("POST / HTTP/1.1\r\nContent-Length:\r\n\r\n", 400),
            ("POST / HTTP/1.1\r\nContent-Length: -1\r\n\r\n", 400),
            // Both framings; chunked alone.
            (
                "POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\nContent-Length: 3\r\n\r\na=1",
                400,
            ),
            (
                "POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n",
                411,
            ),
            // Versions other than 1.0 and 1.1.
            ("GET / HTTP/1.9\r\n\r\n", 505),
            ("GET / HTTP/2.0\r\n\r\n", 505),
            ("GET / HTTP/1.1x\r\n\r\n", 505),
            ("GET / FTP/1.1\r\n\r\n", 400),
            // Request-line shape.
            ("GET  / HTTP/1.1\r\n\r\n", 400),
            ("GET / HTTP/1.1 extra\r\n\r\n", 400),
            ("G\x01T / HTTP/1.1\r\n\r\n", 400),
            // Folding, control characters, repeats.
            ("GET / HTTP/1.1\r\nHost: h\r\n folded\r\n\r\n", 400),
            ("GET / HTTP/1.1\r\nHost: h\x01\r\n\r\n", 400),
            ("GET / HTTP/1.1\r\nX-Xtiond: 1\r\nx-xtiond: 1\r\n\r\n", 400),
            ("GET / HTTP/1.1\r\nOrigin: a\r\nOrigin: b\r\n\r\n", 400),
            ("POST / HTTP/1.1\r\nContent-Length: 99999999\r\n\r\n", 413),
        ];
        for (head, want) in cases {
            assert_eq!(status(head), want, "{}", head.escape_debug());
        }
    }
}
