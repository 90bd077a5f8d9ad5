//! The float type a firmware image was built for.

use super::error::QemuError;
use crate::scenario::FswFloat;
use std::path::Path;

/// Marker the firmware keeps in its image to name its float type.
const FLOAT_MARKER: &[u8] = b"comcal-fsw-float=";

/// The float type a comcal firmware ELF was built for, from the marker it
/// carries; `None` for an image without one.
pub fn firmware_float(elf: &Path) -> Result<Option<FswFloat>, QemuError> {
    let bytes = std::fs::read(elf).map_err(|e| QemuError::Firmware {
        path: elf.to_path_buf(),
        reason: e.to_string(),
    })?;
    let found = bytes
        .windows(FLOAT_MARKER.len() + 3)
        .find_map(|w| w.strip_prefix(FLOAT_MARKER));
    Ok(match found {
        Some(b"f32") => Some(FswFloat::F32),
        Some(b"f64") => Some(FswFloat::F64),
        _ => None,
    })
}
