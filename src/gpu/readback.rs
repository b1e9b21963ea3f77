//! The one readback helper of the engine: map a buffer once its submission is done, check,
//! hand the bytes to the caller, unmap — on every path, errors included.

use std::sync::mpsc;

use super::engine::Inner;
use super::error::GpuError;

/// Maps the first `bytes` of `buffer` (which must have `MAP_READ`) once `submission` has
/// finished, passes them to `f`, and unmaps. A staging copy, where one is needed, is the
/// caller's to encode in that submission.
///
/// # Errors
/// Device loss, a timeout, or a failed mapping, as [`GpuError`] values naming `what`.
pub fn read_mapped<R>(
    engine: &Inner,
    buffer: &wgpu::Buffer,
    bytes: u64,
    submission: wgpu::SubmissionIndex,
    what: &str,
    f: impl FnOnce(&[u8]) -> R,
) -> Result<R, GpuError> {
    let (tx, rx) = mpsc::channel();
    let r = engine.scoped(what, bytes, || {
        buffer.slice(..bytes).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        })
    });
    let result = r.and_then(|()| engine.wait(what, Some(submission))).and_then(|()| {
        // The map's callback runs inside a poll, and a poll that waited for the submission can
        // return before the callback has run (seen on lavapipe under load), or another thread's
        // poll may be the one running it: wait for the report, polling again meanwhile, up to
        // the engine's wait limit.
        let failed = |message: String| GpuError::Readback {
            what: what.to_string(),
            bytes,
            message,
        };
        let deadline = std::time::Instant::now() + super::engine::WAIT_LIMIT;
        loop {
            match rx.recv_timeout(std::time::Duration::from_millis(2)) {
                Ok(Ok(())) => return Ok(()),
                Ok(Err(e)) => return Err(failed(e.to_string())),
                Err(mpsc::RecvTimeoutError::Timeout) if std::time::Instant::now() < deadline => {
                    engine.wait(what, None)?
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    return Err(failed(format!(
                        "the map did not complete within {} s",
                        super::engine::WAIT_LIMIT.as_secs()
                    )))
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(failed("the map was dropped before it completed".to_string()))
                }
            }
        }
    });
    let out = result.and_then(|()| {
        let view = buffer
            .slice(..bytes)
            .get_mapped_range()
            .map_err(|e| GpuError::Readback {
                what: what.to_string(),
                bytes,
                message: e.to_string(),
            })?;
        Ok(f(&view))
    });
    // Unmapping also cancels a map still pending after an error, so the buffer stays usable;
    // the scope keeps a complaint about an unmapped buffer away from the device's handler.
    let scope = engine.device.push_error_scope(wgpu::ErrorFilter::Validation);
    buffer.unmap();
    drop(pollster::block_on(scope.pop()));
    out
}
