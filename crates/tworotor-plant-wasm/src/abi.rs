//! The boundary the harness calls (firmware/rp2040/sim/src/plant.mjs): three `extern "C"`
//! functions, each a one-line delegation after its pointer check. A panic inside the core is,
//! on wasm32-unknown-unknown, a trap: the call ends with a JavaScript exception (which ends the
//! harness's run with its message), never with undefined behaviour in the caller.

use super::{EscPlant, PlantConfig, PlantOut};

/// A new plant at rest, its noise seeded by `seed`; null if the configuration is refused (the
/// defaults never are).
#[unsafe(no_mangle)]
pub extern "C" fn plant_new(seed: u32) -> *mut EscPlant {
    let cfg = PlantConfig {
        seed: u64::from(seed),
        ..Default::default()
    };
    EscPlant::new(&cfg).map_or(std::ptr::null_mut(), |p| Box::into_raw(Box::new(p)))
}

/// Steps the plant one millisecond with the two pulse widths (µs) held; returns its state, which
/// stays valid until the next call with this plant. Null for a null plant.
///
/// # Safety
/// `plant` is null or a pointer from [`plant_new`] not yet passed to [`plant_free`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plant_step(
    plant: *mut EscPlant,
    right_us: f64,
    left_us: f64,
) -> *const PlantOut {
    // SAFETY: the caller passes null or a live pointer from `plant_new` (above).
    match unsafe { plant.as_mut() } {
        Some(p) => p.step(right_us, left_us),
        None => std::ptr::null(),
    }
}

/// Frees a plant.
///
/// # Safety
/// `plant` is null or a pointer from [`plant_new`] not yet passed here.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plant_free(plant: *mut EscPlant) {
    if !plant.is_null() {
        // SAFETY: a live pointer from `plant_new`'s `Box::into_raw`, freed once (the contract).
        drop(unsafe { Box::from_raw(plant) });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_boundary_steps_and_frees_and_takes_null() {
        let p = plant_new(3);
        assert!(!p.is_null());
        // SAFETY: `p` is live until `plant_free` below; the state pointer is read before the
        // next call.
        unsafe {
            let a = *plant_step(p, 1600.0, 1400.0);
            let b = *plant_step(p, 1600.0, 1400.0);
            assert!((a.t - 0.001).abs() < 1e-12 && (b.t - 0.002).abs() < 1e-12);
            assert!(b.theta > a.theta && a.theta > 0.0, "{a:?} {b:?}");
            assert!(plant_step(std::ptr::null_mut(), 1500.0, 1500.0).is_null());
            plant_free(p);
            plant_free(std::ptr::null_mut());
        }
    }
}
