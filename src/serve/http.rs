//! Requests as the viewer accepts them: the path and query string split and percent-decoded
//! strictly (a malformed escape or non-UTF-8 is a 400, never guessed at), parameters checked
//! against documented caps, and the answer as a status, a content type and bytes.

use std::collections::HashMap;

/// Longest accepted request target (path and query), bytes.
pub const MAX_TARGET: usize = 4096;
/// Longest accepted object key, bytes (keys are `dataset/.../name`).
pub const MAX_KEY: usize = 512;

/// One answer.
pub struct Reply {
    pub status: u16,
    pub content_type: &'static str,
    pub body: Vec<u8>,
    /// `Cache-Control` for embedded assets that never change within one binary.
    pub cacheable: bool,
}

impl Reply {
    pub fn json(v: &serde_json::Value) -> Reply {
        Reply {
            status: 200,
            content_type: "application/json",
            body: v.to_string().into_bytes(),
            cacheable: false,
        }
    }

    pub fn bytes(content_type: &'static str, body: Vec<u8>) -> Reply {
        Reply { status: 200, content_type, body, cacheable: false }
    }

    /// An error answer: `{"error": message, "status": status}`.
    pub fn error(status: u16, message: impl Into<String>) -> Reply {
        let v = serde_json::json!({"error": message.into(), "status": status});
        Reply { status, ..Reply::json(&v) }
    }
}

/// A request target that could not be understood.
#[derive(Debug)]
pub struct BadRequest(pub String);

/// The decoded path and query parameters of a request target.
pub struct Target {
    pub path: String,
    pub params: HashMap<String, String>,
}

/// `%XX` and `+` decoded; `None` on a malformed escape or invalid UTF-8.
pub fn percent_decode(s: &str, plus_is_space: bool) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'%' => {
                let hex = b.get(i + 1..i + 3)?;
                let v = u8::from_str_radix(std::str::from_utf8(hex).ok()?, 16).ok()?;
                out.push(v);
                i += 3;
            }
            b'+' if plus_is_space => {
                out.push(b' ');
                i += 1;
            }
            c => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

impl Target {
    pub fn parse(url: &str) -> Result<Target, BadRequest> {
        if url.len() > MAX_TARGET {
            return Err(BadRequest(format!("request target longer than {MAX_TARGET} bytes")));
        }
        let (path, query) = url.split_once('?').unwrap_or((url, ""));
        let path = percent_decode(path, false)
            .ok_or_else(|| BadRequest("malformed percent-escape in the path".into()))?;
        if path.contains('\0') {
            return Err(BadRequest("NUL byte in the path".into()));
        }
        let mut params = HashMap::new();
        for pair in query.split('&').filter(|p| !p.is_empty()) {
            let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
            let k = percent_decode(k, true)
                .ok_or_else(|| BadRequest("malformed percent-escape in the query string".into()))?;
            let v = percent_decode(v, true)
                .ok_or_else(|| BadRequest("malformed percent-escape in the query string".into()))?;
            if params.insert(k.clone(), v).is_some() {
                return Err(BadRequest(format!("query parameter {k:?} given twice")));
            }
        }
        Ok(Target { path, params })
    }

    /// The `key` parameter, checked: present, at most [`MAX_KEY`] bytes, no NUL or control
    /// characters, no `.`/`..` segment, no leading `/`.
    pub fn key(&self) -> Result<&str, BadRequest> {
        let k = self
            .params
            .get("key")
            .map(String::as_str)
            .ok_or_else(|| BadRequest("missing query parameter key".into()))?;
        if k.is_empty() || k.len() > MAX_KEY {
            return Err(BadRequest(format!("key must be 1 to {MAX_KEY} bytes")));
        }
        if k.chars().any(char::is_control) {
            return Err(BadRequest("key contains a control character".into()));
        }
        if k.starts_with('/') || k.split('/').any(|s| s == ".." || s == "." || s.is_empty()) {
            return Err(BadRequest(format!("{k:?} is not an object key (empty, . or .. segment)")));
        }
        Ok(k)
    }

    /// An optional integer parameter in `lo..=hi` (its default when absent).
    pub fn int(&self, name: &str, default: u64, lo: u64, hi: u64) -> Result<u64, BadRequest> {
        match self.params.get(name) {
            None => Ok(default),
            Some(v) => match v.parse::<u64>() {
                Ok(n) if (lo..=hi).contains(&n) => Ok(n),
                _ => Err(BadRequest(format!(
                    "{name} must be an integer from {lo} to {hi}, not {v:?}"
                ))),
            },
        }
    }

    /// An optional string parameter (empty when absent), at most [`MAX_KEY`] bytes.
    pub fn text(&self, name: &str) -> Result<&str, BadRequest> {
        let v = self.params.get(name).map_or("", String::as_str);
        if v.len() > MAX_KEY || v.chars().any(char::is_control) {
            return Err(BadRequest(format!("{name} must be at most {MAX_KEY} printable bytes")));
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_decode_strictly() {
        let t = Target::parse("/api/object?key=ycb%2Fmug&k=5").unwrap();
        assert_eq!(t.path, "/api/object");
        assert_eq!(t.key().unwrap(), "ycb/mug");
        assert_eq!(t.int("k", 10, 1, 50).unwrap(), 5);
        assert!(Target::parse("/api/object?key=%zz").is_err());
        assert!(Target::parse("/api/object?key=%ff%fe").is_err());
        assert!(Target::parse("/a%00b").is_err());
        assert!(Target::parse("/api/object?key=a&key=b").is_err());
        for bad in ["..", "a/../b", "%2e%2e/x", "/abs", "a//b", "a%00b"] {
            let t = Target::parse(&format!("/api/object?key={bad}")).unwrap_or_else(|_| Target {
                path: String::new(),
                params: HashMap::from([("key".to_string(), "\0".to_string())]),
            });
            assert!(t.key().is_err(), "{bad} was accepted");
        }
        let long = format!("/api/object?key={}", "a".repeat(MAX_KEY + 1));
        assert!(Target::parse(&long).unwrap().key().is_err());
        let t = Target::parse("/api/similar?key=a&k=100000").unwrap();
        assert!(t.int("k", 10, 1, 50).is_err());
        assert!(Target::parse("/api/similar?k=-1").unwrap().int("k", 10, 1, 50).is_err());
    }
}
