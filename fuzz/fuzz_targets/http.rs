//! The operator page's HTTP request parser on arbitrary bytes: request line, headers (repeated
//! Content-Length or Host refused), the body. Errors (with their status) are fine; panics,
//! bodies over the limit, unbounded reads, and accepting what another parser could read
//! otherwise (a header name that is not a token, a Content-Length that is not digits,
//! Transfer-Encoding) are not.
#![no_main]
use libfuzzer_sys::fuzz_target;
use xtiond::ui::http;

fuzz_target!(|data: &[u8]| {
    match http::parse_request(data) {
        Ok(req) => {
            assert!(req.body.len() <= http::MAX_BODY);
            assert!(req.headers.iter().filter(|(k, _)| k == "content-length").count() <= 1);
            assert!(req.headers.iter().all(|(k, v)| {
                !k.is_empty()
                    && !k.bytes().any(|b| b.is_ascii_whitespace() || b.is_ascii_uppercase())
                    && !v.bytes().any(|b| b < b' ' && b != b'\t')
            }));
            assert!(req.header("transfer-encoding").is_none());
            if let Some(len) = req.header("content-length") {
                assert!(len.bytes().all(|b| b.is_ascii_digit()), "{len:?}");
                assert_eq!(len.parse::<usize>().ok(), Some(req.body.len()));
            }
            let _ = http::query_param(&req.query, "key");
        }
        Err(http::BadRequest(status, msg)) => {
            assert!((400..=505).contains(&status), "{status} {msg}");
        }
    }
});
