//! Pointer helpers and the FMU-state operations shared by the FMI 2 and FMI 3 boundaries.
//!
//! Both standards pass the same kinds of arguments here (arrays with a length, C strings, an
//! opaque state pointer owned by this library), so the checks and the `unsafe` they need live
//! once, in this file, each with its contract.

use crate::instance::{ModelInstance, Refused, Snapshot};
use std::ffi::{CStr, c_char, c_void};

/// Largest array a call may pass: far above any real use, it keeps a wrong length from
/// turning into a huge slice.
const MAX_N: usize = 1 << 20;

/// Borrows a C array of `n` elements.
///
/// # Safety
/// `p` must point to `n` valid elements when it is not null.
pub(crate) unsafe fn arr<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], Refused> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(format!("{what} is NULL with {n} elements"));
    }
    if n > MAX_N {
        return Err(format!("{what}: {n} elements is more than {MAX_N}"));
    }
    // SAFETY: non-null, and the caller promises n elements.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// Borrows a mutable C array of `n` elements.
///
/// # Safety
/// `p` must point to `n` writable elements when it is not null.
pub(crate) unsafe fn arr_mut<'a, T>(
    p: *mut T,
    n: usize,
    what: &str,
) -> Result<&'a mut [T], Refused> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(format!("{what} is NULL with {n} elements"));
    }
    if n > MAX_N {
        return Err(format!("{what}: {n} elements is more than {MAX_N}"));
    }
    // SAFETY: non-null, and the caller promises n writable elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// Copies a C string.
///
/// # Safety
/// `s` must be null or NUL-terminated.
pub(crate) unsafe fn string(s: *const c_char) -> Option<String> {
    // SAFETY: checked for null; the caller promises NUL termination.
    (!s.is_null()).then(|| unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned())
}

/// Reads category strings into owned names.
///
/// # Safety
/// `p` must point to `n` C strings (each null or NUL-terminated) when it is not null.
pub(crate) unsafe fn strings(p: *const *const c_char, n: usize) -> Result<Vec<String>, Refused> {
    // SAFETY: forwarded contract.
    let cats = unsafe { arr(p, n, "categories") }?;
    // SAFETY: each entry is null or NUL-terminated (the caller's contract).
    Ok(cats
        .iter()
        .map(|&s| unsafe { string(s) }.unwrap_or_default())
        .collect())
}

/// get FMU state: allocates a snapshot, or overwrites the one `*slot` already points to.
///
/// # Safety
/// `slot` must be null or point to a state pointer that is null or came from this library.
pub(crate) unsafe fn get_state(i: &ModelInstance, slot: *mut *mut c_void) -> Result<(), Refused> {
    if slot.is_null() {
        return Err("FMUstate is NULL".into());
    }
    let snap = i.snapshot();
    // SAFETY: slot is valid (checked above, contract).
    let slot = unsafe { &mut *slot };
    if slot.is_null() {
        *slot = Box::into_raw(Box::new(snap)) as *mut c_void;
    } else {
        // SAFETY: a non-null state is a Snapshot allocated by this library.
        unsafe { *(*slot as *mut Snapshot) = snap };
    }
    Ok(())
}

/// Borrows a state.
///
/// # Safety
/// `state` must be null or a live Snapshot from this library.
unsafe fn state_ref<'a>(state: *mut c_void) -> Result<&'a Snapshot, Refused> {
    // SAFETY: forwarded contract.
    unsafe { (state as *const Snapshot).as_ref() }.ok_or_else(|| "FMUstate is NULL".into())
}

/// set FMU state.
///
/// # Safety
/// `state` must be null or a live Snapshot from this library.
pub(crate) unsafe fn set_state(i: &mut ModelInstance, state: *mut c_void) -> Result<(), Refused> {
    // SAFETY: forwarded contract.
    i.restore(unsafe { state_ref(state) }?)
}

/// free FMU state; sets `*slot` to null.
///
/// # Safety
/// `slot` must be null or point to a state pointer that is null or a live Snapshot from this
/// library.
pub(crate) unsafe fn free_state(slot: *mut *mut c_void) -> Result<(), Refused> {
    if slot.is_null() {
        return Err("FMUstate is NULL".into());
    }
    // SAFETY: slot is valid (checked, contract).
    let slot = unsafe { &mut *slot };
    if !slot.is_null() {
        // SAFETY: allocated by Box::into_raw in this file.
        drop(unsafe { Box::from_raw(*slot as *mut Snapshot) });
        *slot = std::ptr::null_mut();
    }
    Ok(())
}

/// Serialized size of a state.
///
/// # Safety
/// `state` as for [`set_state`]; `size` null or writable.
pub(crate) unsafe fn state_size(state: *mut c_void, size: *mut usize) -> Result<(), Refused> {
    // SAFETY: forwarded contract.
    let s = unsafe { state_ref(state) }?;
    // SAFETY: valid out-pointer or null.
    let out = unsafe { size.as_mut() }.ok_or("size is NULL")?;
    *out = s.to_bytes().len();
    Ok(())
}

/// Serializes a state into the host's buffer.
///
/// # Safety
/// `state` as for [`set_state`]; `bytes` must hold `size` writable bytes when not null.
pub(crate) unsafe fn serialize(
    state: *mut c_void,
    bytes: *mut u8,
    size: usize,
) -> Result<(), Refused> {
    // SAFETY: forwarded contract.
    let s = unsafe { state_ref(state) }?;
    let b = s.to_bytes();
    if size < b.len() {
        return Err(format!(
            "buffer of {size} bytes is smaller than the state ({} bytes)",
            b.len()
        ));
    }
    // SAFETY: the host passes a buffer of `size` >= b.len() bytes.
    let out = unsafe { arr_mut(bytes, b.len(), "serializedState") }?;
    out.copy_from_slice(&b);
    Ok(())
}

/// Deserializes a state of this instance's model into `*slot` (replacing what it held).
///
/// # Safety
/// `bytes` must hold `size` bytes when not null; `slot` as for [`free_state`].
pub(crate) unsafe fn deserialize(
    i: &ModelInstance,
    bytes: *const u8,
    size: usize,
    slot: *mut *mut c_void,
) -> Result<(), Refused> {
    // SAFETY: forwarded contract.
    let b = unsafe { arr(bytes, size, "serializedState") }?;
    let snap = Snapshot::from_bytes(b)?;
    if snap.kind() != i.kind() {
        return Err("the serialized state belongs to another model".into());
    }
    if slot.is_null() {
        return Err("FMUstate is NULL".into());
    }
    // SAFETY: slot is valid (checked, contract).
    let slot = unsafe { &mut *slot };
    if !slot.is_null() {
        // SAFETY: a non-null slot holds a Snapshot from this library.
        drop(unsafe { Box::from_raw(*slot as *mut Snapshot) });
    }
    *slot = Box::into_raw(Box::new(snap)) as *mut c_void;
    Ok(())
}
