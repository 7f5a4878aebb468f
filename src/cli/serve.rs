//! `sphonic serve`: the HTTP service until SIGTERM or Ctrl-C.

use super::EXIT_FAILED;
use crate::{ServeArgs, ServeWorkers, WorkerArgs};
use std::process::ExitCode;

/// The API tokens of `--token` (named `default`) and `--tokens-file`.
fn tokens(
    token: Option<String>,
    file: Option<&std::path::Path>,
) -> Result<Vec<sphonic::service::auth::ApiToken>, ExitCode> {
    use sphonic::service::auth;
    let usage = |e: String| {
        eprintln!("error: {e}");
        ExitCode::from(super::EXIT_USAGE)
    };
    let mut tokens = match file {
        Some(path) => auth::read_tokens_file(path).map_err(usage)?,
        None => Vec::new(),
    };
    if let Some(secret) = token.filter(|t| !t.is_empty()) {
        auth::add_token(&mut tokens, auth::DEFAULT_TOKEN_NAME, &secret)
            .map_err(|e| usage(format!("--token and --tokens-file: {e}")))?;
        // --token first: the one an API node relays with.
        tokens.rotate_right(1);
    }
    Ok(tokens)
}

pub(crate) fn cmd_serve(args: ServeArgs) -> ExitCode {
    use sphonic::service::{Config, serve};
    let mut config = Config::new(&args.data);
    config.tokens = match tokens(args.token, args.tokens_file.as_deref()) {
        Ok(t) => t,
        Err(code) => return code,
    };
    config.trusted_proxies = args.trusted_proxy;
    if let Some(n) = args.cpu_workers {
        config.cpu_workers = n.max(1);
    }
    config.database = args.database.filter(|d| !d.is_empty());
    config.store = args.store.filter(|d| !d.is_empty());
    config.store_part_size = args.store_part_size;
    config.lease = std::time::Duration::from_secs_f64(args.lease);
    match args.workers {
        ServeWorkers::All => {}
        ServeWorkers::None => (config.gpu_worker, config.cpu_workers) = (false, 0),
        ServeWorkers::Gpu => config.cpu_workers = 0,
        ServeWorkers::Cpu => config.gpu_worker = false,
    }
    if args.workers != ServeWorkers::All && config.database.is_none() {
        eprintln!(
            "error: --workers {} leaves runs for `sphonic worker` processes, which share the \
             store only through --database postgres://…; without it use --workers all",
            match args.workers {
                ServeWorkers::None => "none",
                ServeWorkers::Gpu => "gpu",
                _ => "cpu",
            }
        );
        return ExitCode::from(super::EXIT_USAGE);
    }
    config.on_shutdown = args.on_shutdown;
    config.limits.max_body_bytes = args.max_body_bytes;
    config.limits.max_particles = args.max_particles;
    config.limits.max_masses = args.max_masses;
    config.limits.max_cells = args.max_cells;
    config.limits.max_steps = args.max_steps;
    config.limits.max_probe_samples = args.max_probe_samples;
    config.limits.max_queued_per_client = args.max_queued_per_client;
    config.limits.max_websockets = args.max_websockets;
    if let Some(m) = args.max_run_memory {
        config.limits.max_run_memory = m;
    }
    config.limits.max_run_seconds = args.max_run_hours * 3600.0;
    config.limits.max_queued = args.max_queued;
    config.limits.min_free_disk = args.min_free_disk;
    config.limits.max_run_file = args.max_run_file;
    let origins = |list: Vec<String>| -> Vec<String> {
        list.into_iter()
            .map(|o| o.trim().trim_end_matches('/').to_string())
            .filter(|o| !o.is_empty() && o != "none")
            .collect()
    };
    config.allowed_origins = origins(args.allow_origin);
    config.open_metrics = args.open_metrics;
    config.keep = args
        .keep_days
        .map(|d| std::time::Duration::from_secs_f64(d * 86_400.0));
    config.max_disk = args.max_disk;
    if let Some(read) = args.allow_read_origin {
        config.read_origins = origins(read);
    }
    let runtime = match runtime() {
        Ok(r) => r,
        Err(code) => return code,
    };
    let result = runtime.block_on(async move {
        let stop = shutdown_signal();
        let listener = tokio::net::TcpListener::bind(args.bind)
            .await
            .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", args.bind))?;
        let addr = listener.local_addr()?;
        if config.database.is_some() {
            config.advertise = Some(advertised(args.advertise.clone(), addr));
        }
        config.allowed_hosts = match args.allowed_hosts {
            Some(hosts) if hosts.iter().any(|h| h.trim() == "*") => None,
            // Names as the Host header carries them, an IPv6 literal without brackets.
            Some(hosts) => Some(
                hosts
                    .iter()
                    .map(|h| {
                        let h = h.trim();
                        let h = h
                            .strip_prefix('[')
                            .and_then(|x| x.strip_suffix(']'))
                            .unwrap_or(h);
                        h.to_ascii_lowercase()
                    })
                    .filter(|h| !h.is_empty())
                    .collect(),
            ),
            None if addr.ip().is_loopback() => {
                Some(sphonic::service::LOOPBACK_HOSTS.map(String::from).to_vec())
            }
            None => None,
        };
        if !addr.ip().is_loopback() && config.tokens.is_empty() {
            tracing::warn!(
                "listening on {addr} without --token: anyone who can reach it can run jobs"
            );
        }
        if let Some(at) = args.foxglove {
            let live = sphonic::sink::foxglove::FoxgloveLive::start(at)
                .await
                .map_err(|e| anyhow::anyhow!(e))?;
            if !live.addr().ip().is_loopback() {
                tracing::warn!(
                    "the Foxglove live view on {} has no authentication: anyone who can reach \
                     it sees every running run",
                    live.addr()
                );
            }
            println!("sphonic serve: Foxglove live view on {}", live.url());
            config.foxglove = Some(std::sync::Arc::new(live));
        }
        println!(
            "sphonic serve: listening on http://{addr} (data in {}, run files in {})",
            args.data.display(),
            files_at(&config, &args.data)
        );
        use std::io::Write;
        let _ = std::io::stdout().flush();
        serve(listener, config, stop).await
    });
    exit_code(result)
}

/// Resolves on Ctrl-C or SIGTERM. The handlers are installed when this is called, not when
/// the future is first polled: `serve` polls it only once the service has started (the
/// store opened, the GPU adapter found: seconds on a software adapter), and a SIGTERM in
/// between, after the start-up line, would otherwise kill the process with the signal's
/// default action instead of stopping it with exit 0. Call it inside the runtime.
pub(crate) fn shutdown_signal() -> impl std::future::Future<Output = ()> + Send + 'static {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let term = signal(SignalKind::terminate());
        let int = signal(SignalKind::interrupt());
        async move {
            match (term, int) {
                (Ok(mut term), Ok(mut int)) => {
                    tokio::select! {
                        _ = term.recv() => {}
                        _ = int.recv() => {}
                    }
                }
                _ => {
                    let _ = tokio::signal::ctrl_c().await;
                }
            }
        }
    }
    #[cfg(not(unix))]
    async {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// `sphonic worker`: the service's workers, heartbeat and reaper on a shared store, with no
/// HTTP API, until SIGTERM or Ctrl-C.
pub(crate) fn cmd_worker(args: WorkerArgs) -> ExitCode {
    use sphonic::service::{Config, serve};
    let cpu = args.cpu.unwrap_or(0);
    if !args.gpu && cpu == 0 {
        eprintln!("error: sphonic worker runs nothing: give --gpu, --cpu N or both");
        return ExitCode::from(super::EXIT_USAGE);
    }
    if let Some(name) = &args.adapter {
        // SAFETY: no other thread runs yet (the runtime and the workers start below).
        unsafe { std::env::set_var("SPHONIC_ADAPTER", name) };
    }
    let mut config = Config::new(&args.data);
    config.database = Some(args.database);
    config.store = args.store.filter(|d| !d.is_empty());
    config.store_part_size = args.store_part_size;
    config.gpu_worker = args.gpu;
    config.cpu_workers = cpu;
    config.lease = std::time::Duration::from_secs_f64(args.lease);
    config.on_shutdown = args.on_shutdown;
    config.limits.min_free_disk = args.min_free_disk;
    config.tokens = match tokens(args.token, args.tokens_file.as_deref()) {
        Ok(t) => t,
        Err(code) => return code,
    };
    // Reached by API nodes, not by browsers: any Host, no cross-origin page.
    config.allowed_hosts = None;
    config.read_origins = Vec::new();
    let runtime = match runtime() {
        Ok(r) => r,
        Err(code) => return code,
    };
    let result = runtime.block_on(async move {
        let stop = shutdown_signal();
        let listener = tokio::net::TcpListener::bind(args.bind)
            .await
            .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", args.bind))?;
        let addr = listener.local_addr()?;
        let advertise = advertised(args.advertise.clone(), addr);
        config.advertise = Some(advertise.clone());
        if !addr.ip().is_loopback() && config.tokens.is_empty() {
            tracing::warn!(
                "the worker's API on {addr} has no --token: anyone who can reach it can read \
                 and submit runs"
            );
        }
        let cpu_runs = format!("lumped and FDTD runs on {cpu} CPU worker(s)");
        let taking = match (args.gpu, cpu) {
            (true, 0) => "SPH runs on the GPU".to_string(),
            (false, _) => cpu_runs,
            (true, _) => format!("SPH runs on the GPU, {cpu_runs}"),
        };
        println!(
            "sphonic worker {}: taking {taking} (run files in {}); streams at {advertise}",
            config.node,
            files_at(&config, &args.data)
        );
        use std::io::Write;
        let _ = std::io::stdout().flush();
        // The service `sphonic serve` runs, with this process's workers and their API.
        serve(listener, config, stop).await
    });
    exit_code(result)
}

/// Where the run files go, for the start-up line; warns of parts a bucket will refuse.
fn files_at(config: &sphonic::service::Config, data: &std::path::Path) -> String {
    match &config.store {
        Some(url) => {
            use sphonic::service::files::MIN_PART_SIZE;
            if config.store_part_size < MIN_PART_SIZE {
                tracing::warn!(
                    "--store-part-size {} is under 5M: S3 and GCS refuse such parts (MinIO and \
                     test servers may take them)",
                    config.store_part_size
                );
            }
            format!(
                "{}, spooled in {}",
                sphonic::service::store::redact_url(url),
                data.join("runs").display()
            )
        }
        None => data.join("runs").display().to_string(),
    }
}

/// `--advertise`, or `http://<address>:<port>` of where this process listens (the host's
/// name where it listens on every address).
fn advertised(given: Option<String>, addr: std::net::SocketAddr) -> String {
    if let Some(url) = given.filter(|u| !u.trim().is_empty()) {
        return url.trim().trim_end_matches('/').to_string();
    }
    if addr.ip().is_unspecified() {
        return format!("http://{}:{}", sphonic::service::host_name(), addr.port());
    }
    match addr {
        std::net::SocketAddr::V4(a) => format!("http://{a}"),
        std::net::SocketAddr::V6(a) => format!("http://[{}]:{}", a.ip(), a.port()),
    }
}

/// The service's async runtime, or the exit code of a process that cannot start one.
fn runtime() -> Result<tokio::runtime::Runtime, ExitCode> {
    sphonic::service::runtime().map_err(|e| {
        eprintln!("error: cannot start the async runtime: {e}");
        ExitCode::from(EXIT_FAILED)
    })
}

/// A service's end as the process's exit code: 0, or the error and 4.
fn exit_code(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}
