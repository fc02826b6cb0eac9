//! What stops a long-running subcommand (`serve`, `firmware-emulator`), through tokio's portable
//! signals so that one function waits on each platform's own: Ctrl-C everywhere, SIGTERM on Unix
//! (a service manager's stop), and on Windows Ctrl-Break and the console's close, logoff and
//! shutdown events (a closed window, a service host's stop). Windows ends the process 5 s after a
//! close event, so a stop must finish within that (`serve` gives its shutdown 2 s).

/// Waits for the first stop request and names it; the error names a signal that cannot be
/// watched.
pub async fn stop_requested() -> Result<&'static str, String> {
    let cannot = |what: &str, e: std::io::Error| format!("cannot watch {what}: {e}");
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let mut term = signal(SignalKind::terminate()).map_err(|e| cannot("SIGTERM", e))?;
        tokio::select! {
            r = tokio::signal::ctrl_c() => r.map(|()| "Ctrl-C").map_err(|e| cannot("Ctrl-C", e)),
            _ = term.recv() => Ok("SIGTERM"),
        }
    }
    #[cfg(windows)]
    {
        use tokio::signal::windows;
        let mut brk = windows::ctrl_break().map_err(|e| cannot("Ctrl-Break", e))?;
        let mut close = windows::ctrl_close().map_err(|e| cannot("the console's close", e))?;
        let mut logoff = windows::ctrl_logoff().map_err(|e| cannot("logoff", e))?;
        let mut shutdown = windows::ctrl_shutdown().map_err(|e| cannot("shutdown", e))?;
        tokio::select! {
            r = tokio::signal::ctrl_c() => r.map(|()| "Ctrl-C").map_err(|e| cannot("Ctrl-C", e)),
            _ = brk.recv() => Ok("Ctrl-Break"),
            _ = close.recv() => Ok("the console closing"),
            _ = logoff.recv() => Ok("a logoff"),
            _ = shutdown.recv() => Ok("a system shutdown"),
        }
    }
    #[cfg(not(any(unix, windows)))]
    {
        tokio::signal::ctrl_c()
            .await
            .map(|()| "Ctrl-C")
            .map_err(|e| cannot("Ctrl-C", e))
    }
}
