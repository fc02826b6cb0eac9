//! Real-time settings for the threads that keep a rig's time (the server's control loop, the
//! emulated MCU), chosen by platform: a real-time priority through the `thread-priority` crate
//! (SCHED_FIFO on Linux, `THREAD_PRIORITY_TIME_CRITICAL` on Windows) and, on Windows, a 1 ms
//! system timer resolution (`timeBeginPeriod`), without which every timed wait (a channel's
//! `recv_timeout` up to the next deadline, a sleep) ends on the default 15.6 ms tick: up to
//! 15.6 ms late in a 24.3 ms period.

/// Gives the calling thread a real-time priority. Unprivileged (Linux without CAP_SYS_NICE or
/// an rtprio limit), the thread keeps its priority and the error says why.
pub fn raise_current_thread() -> Result<(), String> {
    use thread_priority::*;
    #[cfg(windows)]
    let r = set_current_thread_priority(ThreadPriority::Os(
        WinAPIThreadPriority::TimeCritical.into(),
    ));
    #[cfg(unix)]
    let r = {
        // Mid-range of SCHED_FIFO's 1..99: above the async workers and most of the system,
        // below the kernel's own real-time threads.
        let p = ThreadPriorityValue::try_from(50u8).map_err(|e| format!("priority 50: {e}"))?;
        set_thread_priority_and_policy(
            thread_native_id(),
            ThreadPriority::Crossplatform(p),
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
        )
    };
    #[cfg(not(any(unix, windows)))]
    let r: Result<(), String> = Err("no real-time priority on this platform".into());
    r.map_err(|e| format!("cannot raise the thread to real-time priority: {e:?}"))
}

/// A 1 ms system timer resolution on Windows while this value lives (nothing elsewhere: Linux's
/// timers are already precise to the microsecond).
#[derive(Debug)]
pub struct TimerResolution {
    active: bool,
}

impl TimerResolution {
    /// Asks for 1 ms; `is_active` says whether Windows granted it.
    pub fn one_ms() -> TimerResolution {
        #[cfg(windows)]
        // SAFETY: timeBeginPeriod takes a plain integer and has no memory effects; every
        // successful call is matched by one timeEndPeriod in Drop.
        let active = unsafe { windows_sys::Win32::Media::timeBeginPeriod(1) } == 0;
        #[cfg(not(windows))]
        let active = false;
        TimerResolution { active }
    }

    /// Whether the 1 ms resolution is in force because of this value.
    pub fn is_active(&self) -> bool {
        self.active
    }
}

impl Drop for TimerResolution {
    fn drop(&mut self) {
        #[cfg(windows)]
        if self.active {
            // SAFETY: ends the period this value began (see `one_ms`).
            unsafe {
                windows_sys::Win32::Media::timeEndPeriod(1);
            }
        }
    }
}
