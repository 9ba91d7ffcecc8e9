//! Object keys as users type them: `*`/`?` globs over whole keys, and the "did you mean" for a
//! key that is not there. Used by the command line, the exporters and the build's `--objects`.

/// `*` and `?` glob matching over whole keys.
pub fn glob_match(pattern: &str, key: &str) -> bool {
    let (p, k): (Vec<char>, Vec<char>) = (pattern.chars().collect(), key.chars().collect());
    let (mut pi, mut ki, mut star, mut mark) = (0, 0, None, 0);
    while ki < k.len() {
        if pi < p.len() && (p[pi] == '?' || p[pi] == k[ki]) {
            pi += 1;
            ki += 1;
        } else if pi < p.len() && p[pi] == '*' {
            star = Some(pi);
            mark = ki;
            pi += 1;
        } else if let Some(s) = star {
            pi = s + 1;
            mark += 1;
            ki = mark;
        } else {
            return false;
        }
    }
    p[pi..].iter().all(|&c| c == '*')
}

/// Whether `pattern` is a glob (has `*` or `?`) rather than one key.
pub fn is_glob(pattern: &str) -> bool {
    pattern.contains(['*', '?'])
}

/// The stored keys closest to `key` (edit distance at most a third of its length, at least 2;
/// or keys that end with what was typed), best first, at most three.
pub fn did_you_mean<'a>(key: &str, keys: impl IntoIterator<Item = &'a str>) -> Vec<String> {
    let limit = (key.chars().count() / 3).max(2);
    let mut close: Vec<(usize, &str)> = keys
        .into_iter()
        .filter_map(|k| {
            let d = edit_distance(key, k);
            let tail = !key.is_empty() && k.rsplit('/').next() == Some(key);
            (d <= limit || tail).then_some((if tail { 0 } else { d }, k))
        })
        .collect();
    close.sort();
    close.into_iter().take(3).map(|(_, k)| k.to_string()).collect()
}

/// The "; did you mean ...?" sentence for `key`, or nothing.
pub fn suggestion<'a>(key: &str, keys: impl IntoIterator<Item = &'a str>) -> String {
    let near = did_you_mean(key, keys);
    if near.is_empty() {
        String::new()
    } else {
        let quoted: Vec<String> = near.iter().map(|k| format!("\"{k}\"")).collect();
        format!("; did you mean {}?", quoted.join(" or "))
    }
}

/// Levenshtein distance over characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.iter().enumerate() {
        cur[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != cb)).min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs() {
        assert!(glob_match("psb/*", "psb/1298"));
        assert!(glob_match("*", "kit/CeylonTea"));
        assert!(glob_match("ycb/?anana", "ycb/banana"));
        assert!(!glob_match("psb/*", "kit/psb"));
        assert!(glob_match("*/box_*", "meshes/box_04x06x10"));
        assert!(!glob_match("*/box_*", "meshes/sphere"));
    }

    #[test]
    fn suggestions_are_the_nearest_keys() {
        let keys = ["meshes/mug_r04_h10", "meshes/box_04x06x10", "psb/1298", "psb/1299"];
        assert_eq!(did_you_mean("meshes/mug_r04_h1", keys), ["meshes/mug_r04_h10"]);
        assert_eq!(did_you_mean("psb/1297", keys), ["psb/1298", "psb/1299"]);
        assert_eq!(did_you_mean("mug_r04_h10", keys), ["meshes/mug_r04_h10"]);
        assert!(did_you_mean("kit/Teacup", keys).is_empty());
        assert_eq!(suggestion("psb/129", ["psb/1298"]), "; did you mean \"psb/1298\"?");
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }
}
