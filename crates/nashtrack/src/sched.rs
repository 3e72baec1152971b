//! Real-time scheduling for the networked processes (`--rt-priority`).
//!
//! Under Linux's default scheduler a thread that wakes up for a message
//! can wait milliseconds for a core while another runnable thread finishes
//! its slice; with six processes on two cores that is what makes a
//! `--realtime` run with h = 1 ms miss deadlines (docs/benchmarks.md).
//! `SCHED_FIFO` lets the woken thread run at once. Our threads block in
//! epoll between messages, so they cannot starve the machine, but a
//! FIFO thread that spun would: use it for this program only.

use anyhow::bail;

/// Highest priority accepted (Linux's `SCHED_FIFO` range is 1..=99; above
/// 49 competes with the kernel's own threaded interrupts).
pub const MAX_PRIORITY: u8 = 49;

/// Puts the calling thread, and every thread it creates afterwards, under
/// `SCHED_FIFO` at `priority`. Call it before any thread is started.
#[allow(unsafe_code)]
pub fn set_fifo(priority: u8) -> anyhow::Result<()> {
    if !(1..=MAX_PRIORITY).contains(&priority) {
        bail!("invalid `rt-priority`: must be in 1..={MAX_PRIORITY}, got {priority}");
    }
    let param = libc::sched_param {
        sched_priority: priority as libc::c_int,
    };
    // SAFETY: `sched_setscheduler` reads the one `sched_param` we pass by
    // reference for the duration of the call and touches nothing else; pid
    // 0 is the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        let e = std::io::Error::last_os_error();
        bail!(
            "cannot run under SCHED_FIFO at priority {priority}: {e} (needs root or \
             CAP_SYS_NICE, in a container `cap_add: [SYS_NICE]`; or leave out --rt-priority)"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_priorities_are_refused_by_name() {
        for p in [0, MAX_PRIORITY + 1] {
            let e = set_fifo(p).unwrap_err().to_string();
            assert!(e.contains("rt-priority"), "{e}");
        }
    }
}
