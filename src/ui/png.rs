//! One encoded picture shared by every client of `/api/frame.png`.
//!
//! However many clients poll, a picture is drawn and PNG-encoded at most once per frame, and
//! at most [`MAX_RATE`] times a second: the first client that wants a newer picture than the
//! one there is becomes the encoder (it asks the [`Tap`] for the next scene, draws it,
//! encodes it), and every other client waits for that result and gets the same bytes. A client
//! always waits for a picture newer than the one current when it asked (up to
//! [`WAIT`]), so a client polling as fast as it can gets at most `MAX_RATE` answers a second.
//! The drawing and encoding run on a short-lived thread far below the pipeline (nice +15),
//! never on the pipeline thread.

use super::tap::Tap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Pictures encoded per second at most, whatever the number of clients.
pub const MAX_RATE: u32 = 10;
/// How long a client waits for a newer picture (the pipeline's next scene, then its encoding).
const WAIT: Duration = Duration::from_secs(2);
/// How long the encoder waits for the pipeline's next scene.
const SCENE_WAIT: Duration = Duration::from_secs(1);

/// An encoded picture.
pub struct Picture {
    pub png: Vec<u8>,
    /// The tap's number of the scene drawn.
    pub scene: u64,
    pub frame_index: u64,
    pub objects: u32,
    /// The objects with where each and its label were drawn (`/api/objects`).
    pub objects_json: serde_json::Value,
}

#[derive(Default)]
struct State {
    latest: Option<Arc<Picture>>,
    /// Pictures published so far (a re-publication of an unchanged scene counts).
    generation: u64,
    encoding: bool,
    last_encode: Option<Instant>,
    error: Option<String>,
}

/// The shared picture.
#[derive(Default)]
pub struct Pictures {
    state: Mutex<State>,
    done: Condvar,
    encoded: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Pictures {
    /// PNG encodings made so far (whatever the number of clients served).
    pub fn encoded(&self) -> u64 {
        self.encoded.load(Ordering::Relaxed)
    }

    /// A picture newer than the one current now, or the latest there is once [`WAIT`] has
    /// passed; None (with the reason) if there is none at all.
    pub fn next(&self, tap: &Tap) -> Result<Arc<Picture>, String> {
        let deadline = Instant::now() + WAIT;
        let mut st = lock(&self.state);
        let asked_at = st.generation;
        loop {
            if st.generation > asked_at {
                break;
            }
            if !st.encoding {
                st.encoding = true;
                let since = st.last_encode.map(|t| t.elapsed());
                let previous = st.latest.as_ref().map_or(0, |p| p.scene);
                drop(st);
                let result = self.encode(tap, since, previous);
                st = lock(&self.state);
                st.encoding = false;
                st.generation += 1;
                match result {
                    Ok(Some(p)) => {
                        st.latest = Some(Arc::new(p));
                        st.last_encode = Some(Instant::now());
                        st.error = None;
                    }
                    Ok(None) => {}
                    Err(e) => st.error = Some(e),
                }
                self.done.notify_all();
                break;
            }
            match super::wait_until(&self.done, st, deadline) {
                Ok(s) => st = s,
                Err(s) => {
                    st = s;
                    break;
                }
            }
        }
        match (&st.latest, &st.error) {
            (Some(p), _) => Ok(p.clone()),
            (None, Some(e)) => Err(e.clone()),
            (None, None) => Err("no frame processed yet".into()),
        }
    }

    /// The encoder's part: keep to [`MAX_RATE`], get a scene newer than `previous` from the
    /// pipeline, draw and encode it. None when the pipeline has no newer scene (a stalled or
    /// ended input: the last picture stands).
    fn encode(
        &self,
        tap: &Tap,
        since: Option<Duration>,
        previous: u64,
    ) -> Result<Option<Picture>, String> {
        let period = Duration::from_secs(1) / MAX_RATE;
        if let Some(since) = since {
            if since < period {
                std::thread::sleep(period - since);
            }
        }
        let Some((scene, n)) = tap.next_after(previous, SCENE_WAIT) else {
            return Err("no frame processed yet".into());
        };
        if n == previous {
            return Ok(None);
        }
        // Drawn and encoded on a thread of its own far below the pipeline: under load the
        // picture waits, not the pipeline.
        let (png, objects_json) = std::thread::scope(|s| {
            std::thread::Builder::new()
                .name("xtiond-ui-png".into())
                .spawn_scoped(s, || {
                    super::run_below_pipeline(super::ENCODER_NICE);
                    let drawn = scene.draw();
                    let json = scene.objects_json(&drawn);
                    let png = drawn.image.to_png(true).map_err(|e| e.to_string())?;
                    Ok::<_, String>((png, json))
                })
                .map_err(|e| format!("cannot start the encoder: {e}"))?
                .join()
                .map_err(|_| "the encoder panicked".to_string())?
        })?;
        self.encoded.fetch_add(1, Ordering::Relaxed);
        Ok(Some(Picture {
            png,
            scene: n,
            frame_index: scene.frame_index,
            objects: scene.detections.num_objects,
            objects_json,
        }))
    }
}
