//! How big a configuration may be: a control reply (`xtiond get`, the page's `/api/config`)
//! carries the whole configuration in one fixed-size response of
//! [`REPLY_LEN`] bytes, so every value, and the
//! whole, must fit in it. A text value (a path, a URI) is at most [`MAX_VALUE_BYTES`]; the
//! configuration as TOML, and as the `key = value` lines a SET answers with, at most a reply's
//! text. A configuration over either is refused naming its longest value, never cut.

use super::{invalid, Config, ConfigError};
use xtiond_client::transport::control::REPLY_LEN;

/// The longest text value (a model path, `camera.uri`, `ipc.root`, ...), bytes.
pub const MAX_VALUE_BYTES: usize = 1024;

/// The most a reply's text holds (it is NUL-terminated).
const REPLY_TEXT: usize = REPLY_LEN - 1;

/// Every text value within [`MAX_VALUE_BYTES`], and the whole configuration within a control
/// reply, in both of the forms a reply carries it.
pub fn check(cfg: &Config) -> Result<(), ConfigError> {
    let flat = cfg.flat();
    for (key, value) in &flat {
        // `value` is TOML text: a string's quotes and escapes count (they travel too).
        if value.starts_with('"') || value.starts_with('\'') {
            let n = value.len().saturating_sub(2);
            if n > MAX_VALUE_BYTES {
                return Err(invalid(
                    key,
                    format!(
                        "{n} bytes, over the {MAX_VALUE_BYTES} a value may have (the whole \
                         configuration must fit in one control reply of {REPLY_TEXT} bytes)"
                    ),
                ));
            }
        }
    }
    let lines: usize = flat.iter().map(|(k, v)| k.len() + v.len() + 4).sum();
    let toml = cfg.get(None).map(|t| t.len()).unwrap_or(usize::MAX);
    let size = lines.max(toml);
    if size > REPLY_TEXT {
        let (longest, _) = flat
            .iter()
            .max_by_key(|(_, v)| v.len())
            .map(|(k, v)| (k.as_str(), v.len()))
            .unwrap_or(("", 0));
        return Err(invalid(
            longest,
            format!(
                "the whole configuration is {size} bytes, over the {REPLY_TEXT} one control \
                 reply carries (`xtiond get`, the page): shorten the longest values, this one \
                 first"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn long(n: usize) -> String {
        format!("/{}", "m".repeat(n - 1))
    }

    #[test]
    fn a_value_over_the_limit_is_refused_by_name() {
        let mut c = Config::default();
        c.classify.model = Some(PathBuf::from(long(MAX_VALUE_BYTES)));
        check(&c).unwrap();
        c.classify.model = Some(PathBuf::from(long(MAX_VALUE_BYTES + 1)));
        let e = check(&c).unwrap_err().to_string();
        assert!(
            e.contains("`classify.model`") && e.contains("1025 bytes"),
            "{e}"
        );
        // Through every way a value comes in.
        let e = Config::default()
            .with_set("classify.model", &long(3000))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`classify.model`"), "{e}");
        let text = format!("[camera]\nuri = \"{}.xrec\"\n", long(2000));
        let e = Config::from_toml_str(&text).unwrap_err().to_string();
        assert!(e.contains("`camera.uri`"), "{e}");
    }

    #[test]
    fn every_configuration_that_validates_fits_in_one_reply() {
        // Every text value at its longest: still one reply, in both forms.
        let mut c = Config::default();
        c.camera.uri = format!("{}.xrec", long(MAX_VALUE_BYTES - 5));
        c.classify.model = Some(PathBuf::from(long(MAX_VALUE_BYTES)));
        c.classify.pose_model = Some(PathBuf::from(long(MAX_VALUE_BYTES)));
        c.ipc.root = Some(PathBuf::from(long(MAX_VALUE_BYTES)));
        match check(&c) {
            Ok(()) => {
                assert!(c.get(None).unwrap().len() <= REPLY_TEXT);
            }
            Err(e) => panic!("{e}"),
        }
        // Many host names: the whole is over, refused naming a key.
        c.ui.hosts = (0..40)
            .map(|i| format!("robot-{i}.{}", "h".repeat(60)))
            .collect();
        let e = check(&c).unwrap_err().to_string();
        assert!(
            e.contains("whole configuration") && e.contains("8191"),
            "{e}"
        );
    }
}
