//! Reloading the users file without a restart: on SIGHUP, and when the file changes (its
//! size, modification time or inode, looked at every second). A file that does not check is
//! refused with a warning naming the problem and the users in force stay; otherwise every call
//! of a removed or changed user ends at once (`auth` watches the directory), its lease ends
//! and, if it was flying, the rig disarms. The loop never stops.

use super::api::Api;
use super::control_loop::Cmd;
use super::users::{Directory, Reloaded};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, SystemTime};
use tokio::sync::{oneshot, watch};

/// How often the file is looked at.
const POLL: Duration = Duration::from_secs(1);

/// Re-reads the users file and ends the lease of a holder who is gone.
pub fn apply(dir: &Directory, api: &Api) -> Result<Reloaded, String> {
    let r = dir.reload()?;
    if let Some(who) = api.inner.lease.revoke_gone(&dir.current()) {
        // The reply is not waited for: the disarm is the loop's next command, and the lease
        // is already gone, so the loop's lease rule would disarm at its next period anyway.
        let (tx, _rx) = oneshot::channel();
        let _ = api.tell(Cmd::Disarm(
            format!("the control lease holder '{who}' was removed from the users file"),
            tx,
        ));
    }
    Ok(r)
}

/// What identifies a version of the file.
fn stamp(path: &Path) -> Option<(u64, SystemTime, u64)> {
    let m = std::fs::metadata(path).ok()?;
    #[cfg(unix)]
    let ino = std::os::unix::fs::MetadataExt::ino(&m);
    // Without inodes a file replaced by one of the same size and time goes unseen until SIGHUP
    // (there is none on Windows either: there the file watch is all).
    #[cfg(not(unix))]
    let ino = 0;
    Some((m.len(), m.modified().ok()?, ino))
}

/// SIGHUP, where there is one.
#[cfg(unix)]
fn hangups() -> Option<tokio::signal::unix::Signal> {
    match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup()) {
        Ok(s) => Some(s),
        Err(e) => {
            tracing::warn!(target: "tworotor::users", "cannot watch SIGHUP ({e}); the users file is still re-read when it changes");
            None
        }
    }
}

/// Resolves at each SIGHUP; never without one.
async fn hangup(h: &mut Option<Hangups>) -> Option<()> {
    match h {
        #[cfg(unix)]
        Some(h) => h.recv().await,
        _ => std::future::pending().await,
    }
}

#[cfg(unix)]
type Hangups = tokio::signal::unix::Signal;
#[cfg(not(unix))]
type Hangups = ();
#[cfg(not(unix))]
fn hangups() -> Option<Hangups> {
    None
}

fn report(path: &Path, r: Result<Reloaded, String>) {
    match r {
        Ok(r) => tracing::info!(
            target: "tworotor::users",
            "users reloaded from {}: {r}",
            path.display()
        ),
        Err(e) => tracing::warn!(
            target: "tworotor::users",
            "users file refused, the users in force stay: {e}"
        ),
    }
}

/// Reloads on SIGHUP and on a change of the file, until shutdown.
pub async fn watch(dir: Arc<Directory>, api: Api, mut shutdown: watch::Receiver<bool>) {
    let Some(path) = dir.path().map(Path::to_path_buf) else {
        return;
    };
    let mut hup = hangups();
    let mut seen = stamp(&path);
    let mut tick = tokio::time::interval(POLL);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            Some(()) = hangup(&mut hup) => {}
            _ = tick.tick() => {
                if stamp(&path) == seen {
                    continue;
                }
            }
            _ = shutdown.changed() => return,
        }
        seen = stamp(&path);
        report(&path, apply(&dir, &api));
    }
}
