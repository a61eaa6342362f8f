//! The operator page's HTTP request parser on arbitrary bytes: request line, headers (repeated
//! Content-Length or Host refused), the body. Errors (with their status) are fine; panics,
//! bodies over the limit and unbounded reads are not.
#![no_main]
use libfuzzer_sys::fuzz_target;
use xtiond::ui::http;

fuzz_target!(|data: &[u8]| {
    match http::parse_request(data) {
        Ok(req) => {
            assert!(req.body.len() <= http::MAX_BODY);
            assert!(req.headers.iter().filter(|(k, _)| k == "content-length").count() <= 1);
            let _ = http::query_param(&req.query, "key");
        }
        Err(http::BadRequest(status, msg)) => {
            assert!((400..=505).contains(&status), "{status} {msg}");
        }
    }
});
