//! The configuration parser on arbitrary text: TOML, unknown keys, range checks, and the
//! run-time `key=value` path (`Config::with_set`) on what parsed. Errors are fine; panics are
//! not.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = xtiond::config::Config::from_toml_str(text) {
        // What loads must print and read back as the same configuration.
        let back = cfg.get(None).expect("a valid config prints");
        let again = xtiond::config::Config::from_toml_str(&back).expect("its own output loads");
        assert_eq!(again, cfg, "round trip changed the config:\n{back}");
    }
    // The `xtiond set` path: the first line as key=value on the defaults.
    if let Some((k, v)) = text.lines().next().and_then(|l| l.split_once('=')) {
        let _ = xtiond::config::Config::default().with_set(k.trim(), v.trim());
    }
});
