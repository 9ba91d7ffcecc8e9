//! Writing to stdout: one JSON document under `--json`, plain lines otherwise. A closed pipe
//! (`dexnet ls | head`) ends the command quietly with exit code 0.

use std::io::Write;

/// Prints one JSON document and a newline.
pub fn json(value: &serde_json::Value) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, value)?;
    writeln!(out)?;
    out.flush()?;
    Ok(())
}

/// Prints lines of text.
pub fn lines(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()?;
    Ok(())
}

pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            || c.downcast_ref::<serde_json::Error>()
                .is_some_and(|j| j.io_error_kind() == Some(std::io::ErrorKind::BrokenPipe))
    })
}

/// `[a, b, c]` as a JSON array of numbers.
pub fn vec3(v: &[f64; 3]) -> serde_json::Value {
    serde_json::json!([v[0], v[1], v[2]])
}

/// Prints bytes as they are (a completion script, a man page).
pub fn bytes(b: &[u8]) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(b)?;
    out.flush()?;
    Ok(())
}
