//! The viewer's files, embedded at build time: the page (`assets/index.html`, `app.js`,
//! `style.css`) and three.js 0.187.0 from the npm registry (`assets/vendor/three`: the module
//! build, its core, the orbit controls and the MIT licence, unchanged). The orbit controls import
//! the bare name `three`, which a page resolves through an import map; the page's
//! Content-Security-Policy allows no inline script, so the controls are served with that one
//! import pointed at `./three.module.js` instead.

use std::sync::LazyLock;

use super::http::Reply;

const INDEX: &str = include_str!("assets/index.html");
const APP: &str = include_str!("assets/app.js");
const STYLE: &str = include_str!("assets/style.css");
const THREE_MODULE: &str = include_str!("assets/vendor/three/three.module.js");
const THREE_CORE: &str = include_str!("assets/vendor/three/three.core.js");
const ORBIT: &str = include_str!("assets/vendor/three/OrbitControls.js");
const THREE_LICENSE: &str = include_str!("assets/vendor/three/LICENSE");

static ORBIT_SERVED: LazyLock<String> =
    LazyLock::new(|| ORBIT.replacen("} from 'three';", "} from './three.module.js';", 1));

/// The page every route of the viewer loads (it reads `location` to know which to draw).
pub fn page() -> Reply {
    Reply::bytes("text/html; charset=utf-8", INDEX.as_bytes().to_vec())
}

/// An embedded file by name.
pub fn get(name: &str) -> Option<Reply> {
    let (ct, body, cacheable) = match name {
        "app.js" => ("text/javascript; charset=utf-8", APP, false),
        "style.css" => ("text/css; charset=utf-8", STYLE, false),
        "three.module.js" => ("text/javascript; charset=utf-8", THREE_MODULE, true),
        "three.core.js" => ("text/javascript; charset=utf-8", THREE_CORE, true),
        "OrbitControls.js" => ("text/javascript; charset=utf-8", ORBIT_SERVED.as_str(), true),
        "three-LICENSE.txt" => ("text/plain; charset=utf-8", THREE_LICENSE, true),
        _ => return None,
    };
    Some(Reply { cacheable, ..Reply::bytes(ct, body.as_bytes().to_vec()) })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_orbit_controls_import_the_embedded_module() {
        let served = super::ORBIT_SERVED.as_str();
        assert!(served.contains("} from './three.module.js';"));
        assert!(!served.contains("from 'three'"));
        assert!(super::THREE_MODULE.contains("from './three.core.js'"));
    }
}
