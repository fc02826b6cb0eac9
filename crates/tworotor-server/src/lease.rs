//! The control lease: who holds it (an authenticated caller, shown by its user name), the
//! leases lost (and why, so that a late caller is told), and the check every driving call
//! makes: the lease id, held by the same user that acquired it. The deadline itself lives in
//! the loop's `Shared`, so that the loop can disarm on expiry without asking anyone.

use super::auth::Caller;
use super::control_loop::Shared;
use super::error::ServerError;
use super::users::Users;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

/// The metadata key that carries the lease id.
pub const LEASE_HEADER: &str = "tworotor-lease";

/// How many lost leases are remembered with their cause.
const REVOKED_KEPT: usize = 32;

/// The current lease.
#[derive(Debug, Clone)]
struct Holder {
    id: String,
    /// The name it is shown by: the user's (the client's own without authentication).
    name: String,
    caller: Caller,
}

impl Holder {
    /// A lease is used only by the user who acquired it (a leaked lease id is no use to
    /// another user).
    fn owned_by(&self, caller: &Caller) -> Result<(), ServerError> {
        if self.caller.name == caller.name {
            return Ok(());
        }
        Err(ServerError::PermissionDenied(format!(
            "the control lease belongs to user '{}', not to '{}'",
            self.caller.name, caller.name
        )))
    }
}

#[derive(Debug, Default)]
struct Table {
    current: Option<Holder>,
    /// (lease id, why it was lost), newest last.
    revoked: VecDeque<(String, String)>,
    counter: u64,
}

/// The lease table.
#[derive(Debug)]
pub struct Leases {
    table: Mutex<Table>,
    shared: Arc<Shared>,
    timeout: Duration,
}

impl Leases {
    pub fn new(shared: Arc<Shared>, timeout: Duration) -> Self {
        Leases {
            table: Mutex::new(Table::default()),
            shared,
            timeout,
        }
    }

    /// The lease timeout.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// How often a holder must heartbeat (`Lease.heartbeat_interval_ms`): a quarter of the
    /// timeout, so that a beat or two can be late without the lease lapsing, within [5, 1000]
    /// ms. Clients take it from the server instead of each deriving their own.
    pub fn heartbeat_interval(&self) -> Duration {
        (self.timeout / 4).clamp(Duration::from_millis(5), Duration::from_secs(1))
    }

    fn lock(&self) -> Result<MutexGuard<'_, Table>, ServerError> {
        self.table
            .lock()
            .map_err(|_| ServerError::Unavailable("lease table poisoned".into()))
    }

    fn alive(&self) -> bool {
        self.shared.lease_remaining().is_some()
    }

    /// Grants the lease to `caller`, shown as `client` (taking it from a live holder only with
    /// `takeover`); returns its id.
    pub fn acquire(
        &self,
        caller: &Caller,
        client: String,
        takeover: bool,
    ) -> Result<String, ServerError> {
        let mut l = self.lock()?;
        let alive = self.alive();
        if let Some(Holder { id, name: who, .. }) = l.current.clone() {
            if alive && !takeover {
                return Err(ServerError::LeaseHeld(who));
            }
            let why = if alive {
                format!("taken over by '{client}'")
            } else {
                "it expired (no heartbeat within the lease timeout)".to_string()
            };
            revoke(&mut l, id, why);
        }
        l.counter += 1;
        // 128 bits from the system's random source: a lease id cannot be guessed.
        let mut nonce = [0u8; 16];
        getrandom::fill(&mut nonce)
            .map_err(|e| ServerError::Unavailable(format!("no random numbers: {e}")))?;
        let hex: String = nonce.iter().map(|b| format!("{b:02x}")).collect();
        let id = format!("{hex}{:08x}", l.counter);
        l.current = Some(Holder {
            id: id.clone(),
            name: client,
            caller: caller.clone(),
        });
        self.shared.renew_lease(self.timeout);
        Ok(id)
    }

    /// Checks that `id` names the current lease (live or not) and that it is the caller's,
    /// before a release.
    pub fn is_current(&self, id: &str, caller: &Caller) -> Result<(), ServerError> {
        let l = self.lock()?;
        let Some(h) = l.current.as_ref().filter(|c| c.id == id) else {
            return Err(ServerError::PermissionDenied(
                "lease_id does not name the current control lease".into(),
            ));
        };
        h.owned_by(caller)
    }

    /// Ends the current lease (released by its holder).
    pub fn release(&self) -> Result<(), ServerError> {
        let mut l = self.lock()?;
        if let Some(c) = l.current.take() {
            revoke(&mut l, c.id, "it was released".into());
        }
        self.shared.revoke_lease();
        Ok(())
    }

    /// Checks that `id` (the caller's lease header, if any) names the valid lease and that the
    /// caller is the user who acquired it; the error says what to do, or why the lease was lost.
    pub fn check(&self, id: Option<&str>, caller: &Caller) -> Result<(), ServerError> {
        let id = id.ok_or_else(|| {
            ServerError::PermissionDenied(format!(
                "this call needs the control lease: call Session.AcquireControl and send its lease_id in the {LEASE_HEADER} metadata"
            ))
        })?;
        let l = self.lock()?;
        if let Some(h) = &l.current
            && h.id == id
        {
            h.owned_by(caller)?;
            return if self.alive() {
                Ok(())
            } else {
                Err(ServerError::Aborted(format!(
                    "the control lease expired (no heartbeat within {} ms); acquire it again",
                    self.timeout.as_millis()
                )))
            };
        }
        if let Some((_, why)) = l.revoked.iter().find(|(r, _)| r == id) {
            return Err(ServerError::Aborted(format!(
                "the control lease was lost: {why}"
            )));
        }
        Err(ServerError::PermissionDenied(format!(
            "{LEASE_HEADER} does not name the current control lease"
        )))
    }

    /// A heartbeat with lease `id`: renews a valid lease and returns the time left on it.
    pub fn heartbeat(&self, id: &str, caller: &Caller) -> Result<Duration, ServerError> {
        self.check(Some(id), caller)?;
        self.shared.renew_lease(self.timeout);
        Ok(self.shared.lease_remaining().unwrap_or_default())
    }

    /// The name of the live lease's holder ("" when none).
    pub fn holder_name(&self) -> String {
        self.lock()
            .ok()
            .and_then(|l| l.current.as_ref().map(|c| c.name.clone()))
            .filter(|_| self.alive())
            .unwrap_or_default()
    }

    /// Ends the lease at once if its holder's user is no longer one of `users` (removed or
    /// changed by a reload); returns the holder's name if so.
    pub fn revoke_gone(&self, users: &Users) -> Option<String> {
        let mut l = self.lock().ok()?;
        let h = l.current.clone()?;
        if h.caller.still_in(users) {
            return None;
        }
        l.current = None;
        revoke(
            &mut l,
            h.id,
            format!("its holder '{}' was removed from the users file", h.name),
        );
        self.shared.revoke_lease();
        Some(h.name)
    }
}

fn revoke(l: &mut Table, id: String, why: String) {
    l.revoked.push_back((id, why));
    if l.revoked.len() > REVOKED_KEPT {
        l.revoked.pop_front();
    }
}
