//! A control request's text as the daemon reads it (`get_str` of the request's bytes), then as
//! a SET (`key=value` lines, all or nothing, keys fixed at start refused) and as a GET (a
//! dotted key) on the defaults. Errors are fine; panics are not, and what a SET accepts must
//! validate and leave the keys fixed at start alone.
#![no_main]
use libfuzzer_sys::fuzz_target;
use xtiond::config::Config;

fuzz_target!(|data: &[u8]| {
    let text = xtiond_client::transport::get_str(data);
    let cfg = Config::default();
    if let Ok(next) = cfg.with_assignments(&text) {
        next.validate().expect("an accepted SET validates");
        // And its whole configuration fits in one control reply.
        let whole = next.get(None).expect("an accepted SET's configuration prints");
        assert!(whole.len() < xtiond_client::transport::control::REPLY_LEN);
        assert!(
            cfg.changed_keys(&next).iter().all(|k| !Config::is_fixed_key(k)),
            "a SET changed a key fixed at start: {text:?}"
        );
    }
    let _ = cfg.get(Some(text.trim()));
});
