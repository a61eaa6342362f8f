//! The control service: get and set parameters of a running daemon (request-response).
//!
//! A request carries `op` (GET or SET) and text: for GET an optional dotted key, for SET one or
//! more `key=value` lines. The response says whether it was applied and carries the resulting
//! values or the reason for refusal. A SET is all-or-nothing: if any value is invalid nothing
//! changes.

use super::{get_str, open_error, port_error, put_str, server_error, service_name, IpcError};
use crate::IpcConfig;
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use std::time::Duration;

pub const SERVICE: &str = "control";
pub const OP_GET: u32 = 0;
pub const OP_SET: u32 = 1;
pub const TEXT_LEN: usize = 2048;
pub const REPLY_LEN: usize = 8192;

#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("xtiond::ControlRequest")]
pub struct Request {
    pub op: u32,
    pub text: [u8; TEXT_LEN],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("xtiond::ControlResponse")]
pub struct Response {
    /// 1 = done, 0 = refused (text says why).
    pub ok: u32,
    /// Config version after the request.
    pub version: u64,
    pub text: [u8; REPLY_LEN],
}

type Factory = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    Request,
    (),
    Response,
    (),
>;

fn factory(node: &Node<ipc::Service>, cfg: &IpcConfig, create: bool) -> Result<Factory, IpcError> {
    let b = node
        .service_builder(&service_name(cfg, SERVICE)?)
        .request_response::<Request, Response>()
        .max_servers(1)
        .max_active_requests_per_client(2);
    if create {
        // The daemon sets the number of client slots; a client takes whatever it set.
        b.max_clients(cfg.max_control_clients)
            .max_nodes(super::node_slots(cfg.max_control_clients))
            .open_or_create()
            .map_err(|e| open_error(cfg, SERVICE, e))
    } else {
        b.open().map_err(|e| open_error(cfg, SERVICE, e))
    }
}

fn port(e: impl std::fmt::Debug) -> IpcError {
    port_error(SERVICE)(&e)
}

/// The daemon's end: answers requests with a handler.
pub struct ControlServer(Server<ipc::Service, Request, (), Response, ()>);

impl ControlServer {
    pub fn create(node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<Self, IpcError> {
        Ok(ControlServer(
            factory(node, cfg, true)?
                .server_builder()
                .create()
                .map_err(server_error(cfg, SERVICE))?,
        ))
    }

    /// Answer every pending request with `handle(op, text) -> (ok, version, reply)`.
    pub fn serve(
        &self,
        mut handle: impl FnMut(u32, &str) -> (bool, u64, String),
    ) -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(req) = self.receive()? {
            let (ok, version, reply) = handle(req.op(), &req.text());
            req.respond(ok, version, &reply)?;
            n += 1;
        }
        Ok(n)
    }

    /// The next request, if one is waiting: answer it now or later ([`Incoming::respond`]),
    /// on this thread.
    pub fn receive(&self) -> Result<Option<Incoming>, IpcError> {
        Ok(self.0.receive().map_err(port)?.map(Incoming))
    }
}

/// A request received and not answered yet. Its caller waits for the answer until its own
/// timeout; [`Incoming::is_connected`] turns false once it has stopped waiting.
pub struct Incoming(ActiveRequest<ipc::Service, Request, (), Response, ()>);

impl Incoming {
    pub fn op(&self) -> u32 {
        self.0.payload().op
    }

    pub fn text(&self) -> String {
        get_str(&self.0.payload().text)
    }

    /// False once the caller has stopped waiting for the answer (its timeout, or it closed
    /// its client): an answer would reach nobody.
    pub fn is_connected(&self) -> bool {
        self.0.is_connected()
    }

    /// Send the answer: `ok` (applied or refused), the configuration version, the text.
    pub fn respond(self, ok: bool, version: u64, reply: &str) -> Result<(), IpcError> {
        let (ok, reply) = fit_reply(self.op(), ok, reply.to_string());
        let resp = self.0.loan_uninit().map_err(port)?;
        let mut r = Response {
            ok: ok as u32,
            version,
            text: [0; REPLY_LEN],
        };
        put_str(&mut r.text, &reply);
        resp.write_payload(r).send().map_err(port)?;
        Ok(())
    }
}

/// A reply as it can travel: never cut silently. One over the response's text (the
/// daemon's configuration limits keep every GET and SET answer within it) becomes, for a GET,
/// a refusal saying so (a cut value or configuration would read as another one); otherwise
/// (a long refusal, or a SET that was applied: its outcome stands) it is cut at a character
/// boundary and says it was.
pub fn fit_reply(op: u32, ok: bool, reply: String) -> (bool, String) {
    let max = REPLY_LEN - 1;
    if reply.len() <= max {
        return (ok, reply);
    }
    tracing::warn!(
        bytes = reply.len(),
        "a control reply over {max} bytes (the response's text); cut"
    );
    if op == OP_GET && ok {
        return (
            false,
            format!(
                "the answer is {} bytes, over the {max} a control response carries: not sent",
                reply.len()
            ),
        );
    }
    let note = format!(" [... cut: {} bytes in all]", reply.len());
    let mut n = max - note.len();
    while !reply.is_char_boundary(n) {
        n -= 1;
    }
    (ok, format!("{}{note}", &reply[..n]))
}

/// A client's end.
pub struct ControlClient(Client<ipc::Service, Request, (), Response, ()>);

impl ControlClient {
    pub fn open(node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<Self, IpcError> {
        use iceoryx2::service::port_factory::client::ClientCreateError as E;
        let f = factory(node, cfg, false)?;
        let slots = f.static_config().max_clients();
        Ok(ControlClient(f.client_builder().create().map_err(
            |e| match e {
                E::ExceedsMaxSupportedClients => IpcError::Port {
                    service: SERVICE.into(),
                    message: format!(
                        "all {slots} control client slots are taken (other xtiond get/set, the \
                         operator page and controllers hold them); the daemon's \
                         ipc.max_control_clients sets how many"
                    ),
                },
                e => port(e),
            },
        )?))
    }

    /// Send a request and wait for the answer: `(ok, version, text)`.
    pub fn call(
        &self,
        op: u32,
        text: &str,
        timeout: Duration,
    ) -> Result<(bool, u64, String), IpcError> {
        if text.len() >= TEXT_LEN {
            return Err(IpcError::Port {
                service: SERVICE.into(),
                message: format!("request longer than {} bytes", TEXT_LEN - 1),
            });
        }
        let mut req = Request {
            op,
            text: [0; TEXT_LEN],
        };
        put_str(&mut req.text, text);
        let pending = self.0.send_copy(req).map_err(port)?;
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(r) = pending.receive().map_err(port)? {
                return Ok((
                    r.payload().ok == 1,
                    r.payload().version,
                    get_str(&r.payload().text),
                ));
            }
            if std::time::Instant::now() >= deadline {
                return Err(IpcError::Timeout(timeout));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_too_long_are_never_cut_silently() {
        let short = "segment.plane_mode = \"single\"\n".to_string();
        assert_eq!(fit_reply(OP_SET, true, short.clone()), (true, short));
        let long = "é".repeat(REPLY_LEN);
        // A GET that would arrive cut is refused, saying why.
        let (ok, text) = fit_reply(OP_GET, true, long.clone());
        assert!(
            !ok && text.contains(&format!("{} bytes", long.len())),
            "{text}"
        );
        // A SET's outcome stands; its text says it was cut, and fits.
        for (op, ok) in [(OP_SET, true), (OP_SET, false), (OP_GET, false)] {
            let (ok2, text) = fit_reply(op, ok, long.clone());
            assert_eq!(ok2, ok);
            assert!(text.len() < REPLY_LEN, "{}", text.len());
            assert!(text.ends_with(&format!("cut: {} bytes in all]", long.len())));
        }
    }
}
