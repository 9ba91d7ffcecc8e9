//! `dexnet serve`: a local, read-only web viewer of one database (or one release). The pages and
//! their JavaScript, three.js included (`assets/vendor/three`, MIT, from the npm registry), are
//! embedded in the binary; nothing is read from beside it or fetched from the network.
//!
//! HTTP is `tiny_http`: synchronous, no async runtime, a few small dependencies, enough for a
//! loopback viewer. A fixed pool of workers takes requests; each answer opens one snapshot
//! through [`lease::StoreLease`], which closes the file when no request is in flight, so an
//! idle viewer never blocks `dexnet build`. Every answer is caught: a panic (a bug, or redb on
//! a damaged file) is a 500 with one sentence, and the worker lives on.
//!
//! Uses the pipeline's jobs and [`crate::pipeline::snapshot`]; prints nothing (the command
//! line prints the URL).

pub mod api;
pub mod assets;
pub mod http;
pub mod lease;
pub mod payload;

use std::net::SocketAddr;
use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::Arc;

use crate::pipeline::snapshot::Snapshot;
use crate::store::StoreError;
use http::{Reply, Target};
use lease::StoreLease;

/// How the viewer is started.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    pub db: PathBuf,
    /// The path as the user typed it, for messages.
    pub shown: String,
    pub release: Option<String>,
    /// Address to listen on, e.g. `127.0.0.1` (the default) or `0.0.0.0`.
    pub bind: String,
    /// Port; 0 picks a free one.
    pub port: u16,
    /// `--experiment DIR`: an experiment's output folder whose plots the viewer shows.
    pub experiment: Option<PathBuf>,
    /// Requests answered at once.
    pub workers: usize,
}

/// Why the viewer could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServeError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Snapshot(#[from] crate::pipeline::snapshot::SnapshotError),
    #[error("cannot listen on {addr}: {reason}")]
    Listen { addr: String, reason: String },
    #[error("experiment folder {0} is not a readable folder")]
    Experiment(String),
}

/// The HTTP status of a store error.
pub fn status_of(e: &StoreError) -> u16 {
    match e {
        StoreError::NoObject { .. } => 404,
        StoreError::Busy { .. } => 503,
        StoreError::Missing { .. } => 503,
        _ => 500,
    }
}

/// The viewer's state shared by its workers.
pub struct Viewer {
    pub opts: ServeOptions,
    lease: StoreLease,
    rows: api::RowCache,
    /// The last `/api/stats` document and the generation it describes.
    stats: std::sync::Mutex<Option<(u64, serde_json::Value)>>,
}

/// A bound viewer, ready to [`Running::run`].
pub struct Running {
    server: Arc<tiny_http::Server>,
    viewer: Arc<Viewer>,
    addr: SocketAddr,
}

impl Viewer {
    /// Checks that the database (and release) opens, then lets go of it.
    pub fn new(opts: ServeOptions) -> Result<Viewer, ServeError> {
        if let Some(dir) = &opts.experiment
            && !dir.is_dir()
        {
            return Err(ServeError::Experiment(dir.display().to_string()));
        }
        let viewer = Viewer {
            lease: StoreLease::new(&opts.db),
            opts,
            rows: Default::default(),
            stats: Default::default(),
        };
        {
            let held = viewer.lease.acquire()?;
            Snapshot::begin(held.store(), &viewer.opts.shown, viewer.opts.release.as_deref())?;
        }
        Ok(viewer)
    }

    /// Whether the viewer holds the file open now.
    pub fn holds_file(&self) -> bool {
        self.lease.is_open()
    }

    /// The answer to `GET url`, whatever the url: never panics.
    pub fn answer(&self, method: &str, url: &str) -> Reply {
        if method != "GET" && method != "HEAD" {
            return Reply::error(405, format!("{method} is not supported: the viewer only reads"));
        }
        match std::panic::catch_unwind(AssertUnwindSafe(|| self.route(url))) {
            Ok(r) => r,
            Err(panic) => {
                let e = StoreError::Damaged {
                    path: self.opts.db.clone(),
                    detail: crate::store::panic_message(&*panic),
                };
                Reply::error(500, e.to_string())
            }
        }
    }

    fn route(&self, url: &str) -> Reply {
        let t = match Target::parse(url) {
            Ok(t) => t,
            Err(b) => return b.into(),
        };
        let path = t.path.as_str();
        if let Some(name) = path.strip_prefix("/assets/") {
            return assets::get(name)
                .unwrap_or_else(|| Reply::error(404, format!("no asset {name:?}")));
        }
        match path {
            "/" | "/index.html" | "/object" | "/experiment" => return assets::page(),
            "/api/experiment" => return api::experiment(self),
            "/api/experiment/file" => return api::experiment_file(self, &t).unwrap_or_else(|e| e),
            _ => {}
        }
        if !path.starts_with("/api/") {
            return Reply::error(404, format!("no page {path:?}"));
        }
        let needs_key = matches!(
            path,
            "/api/object"
                | "/api/mesh"
                | "/api/grasps"
                | "/api/sdf"
                | "/api/similar"
                | "/api/plan"
                | "/api/thumbnail"
        );
        if !needs_key && !matches!(path, "/api/stats" | "/api/objects") {
            return Reply::error(404, format!("no API endpoint {path:?} (the README lists them)"));
        }
        let key = if needs_key {
            match t.key() {
                Ok(k) => Some(k.to_string()),
                Err(b) => return b.into(),
            }
        } else {
            None
        };
        let held = match self.lease.acquire() {
            Ok(h) => h,
            Err(e) => return Reply::error(status_of(&e), e.to_string()),
        };
        let r = self.with_snapshot(&held, &t, path, key.as_deref());
        drop(held);
        r
    }

    fn with_snapshot(
        &self,
        held: &lease::Held<'_>,
        t: &Target,
        path: &str,
        key: Option<&str>,
    ) -> Reply {
        let s = match Snapshot::begin(held.store(), &self.opts.shown, self.opts.release.as_deref())
        {
            Ok(s) => s,
            Err(e) => return e.into(),
        };
        let key = key.unwrap_or_default();
        let r = match path {
            "/api/stats" => api::stats(self, &s),
            "/api/objects" => api::objects(self, &s, t),
            "/api/object" => api::object(&s, key),
            "/api/mesh" => api::mesh(&s, key),
            "/api/grasps" => api::grasps(&s, key),
            "/api/sdf" => api::sdf(&s, t, key),
            "/api/similar" => api::similar(&s, t, key),
            "/api/plan" => api::plan(&s, t, key),
            _ => api::thumbnail(&s, t, key),
        };
        r.unwrap_or_else(|e| e)
    }
}

impl Running {
    /// Binds the listening socket for `viewer`.
    pub fn bind(viewer: Viewer) -> Result<Running, ServeError> {
        let addr = format!("{}:{}", viewer.opts.bind, viewer.opts.port);
        let listen = |reason: String| ServeError::Listen { addr: addr.clone(), reason };
        let target = std::net::ToSocketAddrs::to_socket_addrs(&addr)
            .map_err(|e| listen(e.to_string()))?
            .next()
            .ok_or_else(|| listen("the address resolves to nothing".into()))?;
        let listener = nodelay_listener(target).map_err(|e| listen(e.to_string()))?;
        let server =
            tiny_http::Server::from_listener(listener, None).map_err(|e| listen(e.to_string()))?;
        let addr = server
            .server_addr()
            .to_ip()
            .ok_or_else(|| ServeError::Listen { addr, reason: "not an IP socket".into() })?;
        Ok(Running { server: Arc::new(server), viewer: Arc::new(viewer), addr })
    }

    /// The address it listens on (the port chosen when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The viewer's address as a URL to open.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// Answers requests until the process ends.
    pub fn run(self) {
        let workers: Vec<_> = (0..self.viewer.opts.workers.max(1))
            .map(|_| {
                let (server, viewer) = (self.server.clone(), self.viewer.clone());
                std::thread::spawn(move || {
                    while let Ok(req) = server.recv() {
                        respond(&viewer, req);
                    }
                })
            })
            .collect();
        for w in workers {
            let _ = w.join();
        }
    }
}

/// A listening socket with TCP_NODELAY, which the connections it accepts inherit (Linux and
/// macOS), so that answers leave as tiny_http writes them.
fn nodelay_listener(addr: SocketAddr) -> std::io::Result<std::net::TcpListener> {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::for_address(addr), Type::STREAM, Some(Protocol::TCP))?;
    socket.set_reuse_address(true)?;
    socket.set_tcp_nodelay(true)?;
    socket.bind(&addr.into())?;
    socket.listen(128)?;
    Ok(socket.into())
}

fn respond(viewer: &Viewer, req: tiny_http::Request) {
    let method = req.method().as_str().to_string();
    let reply = viewer.answer(&method, req.url());
    let header = |k: &str, v: &str| tiny_http::Header::from_bytes(k.as_bytes(), v.as_bytes()).ok();
    // Always a Content-Length (no chunked framing): the bodies are in memory anyway.
    let mut resp = tiny_http::Response::from_data(reply.body)
        .with_status_code(reply.status)
        .with_chunked_threshold(usize::MAX);
    let headers = [
        header("Content-Type", reply.content_type),
        header("Cache-Control", if reply.cacheable { "max-age=86400" } else { "no-store" }),
        header("X-Content-Type-Options", "nosniff"),
        header(
            "Content-Security-Policy",
            "default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'",
        ),
    ];
    for h in headers.into_iter().flatten() {
        resp.add_header(h);
    }
    // A client that went away mid-answer is not the viewer's problem.
    let _ = req.respond(resp);
}
