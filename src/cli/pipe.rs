//! A closed output pipe (`xtiond segment ... --json | head -c 100`) ends the command quietly
//! with status 0, as `head` and the shell expect, whichever subcommand was printing: no panic
//! message and no error line.
//!
//! Rust ignores SIGPIPE, so a write to a closed pipe fails with `BrokenPipe`: `println!`
//! panics on it ("failed printing to stdout"), and `writeln!(...)?` returns it as an error.
//! [`install`] turns the first into a quiet exit; [`is_broken_pipe`] lets `main` do the same
//! for the second.

/// Make a panic from printing to a closed stdout or stderr a quiet exit with status 0; every
/// other panic is reported as before.
pub fn install() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        let printing = msg.starts_with("failed printing to stdout")
            || msg.starts_with("failed printing to stderr");
        if printing && msg.contains("Broken pipe") {
            std::process::exit(0);
        }
        previous(info)
    }));
}

/// Whether `e` (or one of its causes) is a write to a closed pipe.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
