//! Zero copy from the driver: OpenNI2 takes its frame buffers from a pool of loaned
//! shared-memory frames, so a driver that fills the buffers it is handed (`Dummy`, PS1080)
//! writes the pixels straight into the sample a subscriber will read.
//!
//! A [`RawFrame`] holds a depth and a colour image, but OpenNI2 allocates the two streams'
//! buffers separately, on the drivers' threads. The pool therefore hands out *halves*:
//!
//! - every pooled frame has a position 0, 1, 2, …; each stream has a cursor, and its n-th
//!   allocation takes its half (depth or colour array) of the frame at position n. The n-th
//!   depth and n-th colour frame of a device land in the same sample (for `Dummy` they are
//!   the same device frame: both streams number their frames by allocation);
//! - a delivered pair whose halves are both in one frame is published as it is
//!   (`copies = 0`);
//! - a split pair (a frame dropped on one stream, the pool out of frames, a driver that
//!   ignores the allocator) is completed by copying the missing image into a frame whose half
//!   is free — the depth's, else the colour's, else a freshly loaned one (`copies = 1`) —
//!   and the cursors are realigned by the positions the pair was found at;
//! - when the pool has no frame ready at a stream's cursor (or is closed), the allocator hands
//!   out a heap buffer instead of returning null (a null makes the `Dummy` driver spin); such
//!   frames are copied.
//!
//! Threads: the allocator runs on OpenNI2/driver threads and only deals in addresses, under
//! one mutex; the samples themselves (not `Send` for iceoryx2's `ipc` service) stay with the
//! thread that owns the [`PairPool`] (the grab thread), which loans, places and sends them.
//! The pool lock is never held while calling into OpenNI2 (frame release calls `free` under
//! OpenNI2's own locks, on whichever thread releases).
//!
//! Teardown: [`PairPool::close`] before the streams stop (from then on only heap buffers are
//! handed out), then drop the camera (streams stopped, driver threads given their grace,
//! streams destroyed), then the pool. OpenNI2 may call `free` for pooled halves later (up
//! to `oniShutdown`); the allocator outlives the pool for that and only forgets the address.

use super::openni::FrameAllocator;
use super::openni_camera::{copy_frame_color, copy_frame_depth, FramePair};
use super::CameraError;
use std::alloc::Layout;
use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex, MutexGuard};
use xtiond_client::frame::{FrameHeader, RawFrame, MAX_PIXELS};

/// A loaned frame the pool may hand to the driver: its address stays valid while it is held.
pub trait FrameBuffer {
    fn frame_ptr(&self) -> *mut RawFrame;
}

/// A frame slot loaned from the frames service: the driver writes into shared memory.
impl FrameBuffer for xtiond_client::transport::frames::FrameSlot {
    fn frame_ptr(&self) -> *mut RawFrame {
        self.as_ptr()
    }
}

/// Which image of a [`RawFrame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Half {
    Depth = 0,
    Color = 1,
}

const DEPTH_OFFSET: usize = std::mem::offset_of!(RawFrame, depth);
const COLOR_OFFSET: usize = std::mem::offset_of!(RawFrame, color);
// Halves of a 16-byte aligned frame are 16-byte aligned, as OpenNI2's own buffers are (the
// frames service aligns payloads to 64).
const _: () = assert!(DEPTH_OFFSET.is_multiple_of(16) && COLOR_OFFSET.is_multiple_of(16));
const DEPTH_BYTES: usize = MAX_PIXELS * 2;
const COLOR_BYTES: usize = MAX_PIXELS * 3;

impl Half {
    fn offset(self) -> usize {
        match self {
            Half::Depth => DEPTH_OFFSET,
            Half::Color => COLOR_OFFSET,
        }
    }
    fn capacity(self) -> usize {
        match self {
            Half::Depth => DEPTH_BYTES,
            Half::Color => COLOR_BYTES,
        }
    }
    fn other(self) -> Half {
        match self {
            Half::Depth => Half::Color,
            Half::Color => Half::Depth,
        }
    }
}

/// What became of the buffers handed out and the pairs placed, since the pool was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PoolStats {
    /// Halves of pooled shared-memory frames handed to OpenNI2.
    pub pooled: u64,
    /// Heap buffers handed out instead (pool empty at the cursor, closed, or frame too big).
    pub heap: u64,
    /// Pairs published with both images where the driver wrote them (no copy).
    pub in_place: u64,
    /// Pairs that needed one image copied into the other's frame.
    pub split: u64,
    /// Pairs copied into a freshly loaned frame (neither half usable in place).
    pub fresh: u64,
    /// Cursor realignments after split pairs.
    pub realigned: u64,
    /// Loaned samples set aside because OpenNI2 still held their previous use.
    pub parked: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum HalfState {
    /// Not handed out (yet); claimable.
    Unlent,
    /// Handed to OpenNI2 by allocation generation `gen`, not given back.
    Lent { gen: u64 },
    /// Given back by OpenNI2 (the frame was released), or claimed by a pair being published.
    Done,
}

struct Entry {
    base: usize,
    halves: [HalfState; 2],
    /// Chosen to carry a pair (sent or being sent): never lent again.
    taken: bool,
}

impl Entry {
    fn any_lent(&self) -> bool {
        self.halves
            .iter()
            .any(|h| matches!(h, HalfState::Lent { .. }))
    }
}

struct HeapBuf {
    layout: Layout,
    half: Half,
    position: u64,
    gen: u64,
}

struct Inner {
    entries: BTreeMap<u64, Entry>,
    /// Address of a lent pooled half → (position, half).
    lent: HashMap<usize, (u64, Half)>,
    heap: HashMap<usize, HeapBuf>,
    cursor: [u64; 2],
    generation: u64,
    closed: bool,
    stats: PoolStats,
}

type SharedInner = Arc<Mutex<Inner>>;

fn lock(m: &Mutex<Inner>) -> MutexGuard<'_, Inner> {
    // The state is plain bookkeeping: usable after a panic elsewhere.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Inner {
    fn allocate(&mut self, half: Half, size: usize) -> *mut u8 {
        let position = self.cursor[half as usize];
        self.cursor[half as usize] += 1;
        if !self.closed && size <= half.capacity() {
            if let Some(e) = self.entries.get_mut(&position) {
                if !e.taken && e.halves[half as usize] == HalfState::Unlent {
                    e.halves[half as usize] = HalfState::Lent {
                        gen: self.generation,
                    };
                    let addr = e.base + half.offset();
                    self.lent.insert(addr, (position, half));
                    self.stats.pooled += 1;
                    return addr as *mut u8;
                }
            }
        }
        let Ok(layout) = Layout::from_size_align(size.max(1), 64) else {
            return std::ptr::null_mut();
        };
        // SAFETY: non-zero size.
        let p = unsafe { std::alloc::alloc(layout) };
        if !p.is_null() {
            self.heap.insert(
                p as usize,
                HeapBuf {
                    layout,
                    half,
                    position,
                    gen: self.generation,
                },
            );
            self.stats.heap += 1;
        }
        p
    }

    fn free(&mut self, ptr: *mut u8) {
        let addr = ptr as usize;
        if let Some((position, half)) = self.lent.remove(&addr) {
            if let Some(e) = self.entries.get_mut(&position) {
                e.halves[half as usize] = HalfState::Done;
            }
        } else if let Some(b) = self.heap.remove(&addr) {
            // SAFETY: allocated in `allocate` with this layout, freed once (removed above).
            unsafe { std::alloc::dealloc(ptr, b.layout) };
        } else {
            tracing::warn!(ptr = ?ptr, "OpenNI2 freed a frame buffer the pool never handed out");
        }
    }

    /// Where a delivered image is: (position, allocation generation, pooled?).
    fn locate(&self, addr: usize, half: Half) -> Option<(u64, u64, bool)> {
        if let Some(&(p, h)) = self.lent.get(&addr) {
            if h == half {
                if let Some(HalfState::Lent { gen }) =
                    self.entries.get(&p).map(|e| e.halves[half as usize])
                {
                    return Some((p, gen, true));
                }
            }
            return None;
        }
        self.heap
            .get(&addr)
            .filter(|b| b.half == half)
            .map(|b| (b.position, b.gen, false))
    }

    /// Whether the pooled frame at `position` can carry a pair whose `half` image is in it:
    /// not taken, and its other half not lent to some other frame (`other_addr` is the pair's
    /// other image).
    fn usable(&self, position: u64, half: Half, other_addr: Option<usize>) -> bool {
        let Some(e) = self.entries.get(&position) else {
            return false;
        };
        let o = half.other();
        !e.taken
            && match e.halves[o as usize] {
                HalfState::Lent { .. } => other_addr == Some(e.base + o.offset()),
                _ => true,
            }
    }

    /// Decide where a pair goes; marks the chosen frame taken.
    fn plan(&mut self, depth: usize, color: Option<usize>) -> Plan {
        let d = self.locate(depth, Half::Depth);
        let c = color.and_then(|c| self.locate(c, Half::Color));
        // Realign after a split of two halves handed out under the current alignment.
        if let (Some((pd, gd, _)), Some((pc, gc, _))) = (d, c) {
            if pd != pc && gd == self.generation && gc == self.generation {
                if pc > pd {
                    self.cursor[Half::Depth as usize] += pc - pd;
                } else {
                    self.cursor[Half::Color as usize] += pd - pc;
                }
                self.generation += 1;
                self.stats.realigned += 1;
            }
        }
        let target = match (d, c) {
            (Some((pd, _, true)), _) if self.usable(pd, Half::Depth, color) => {
                let in_place =
                    color.is_none() || c.is_some_and(|(pc, _, pooled)| pooled && pc == pd);
                Some((pd, false, color.is_some() && !in_place))
            }
            (_, Some((pc, _, true))) if self.usable(pc, Half::Color, Some(depth)) => {
                Some((pc, true, false))
            }
            _ => None,
        };
        let plan = match target {
            Some((position, copy_depth, copy_color)) => {
                let e = self.entries.get_mut(&position).expect("usable entry");
                e.taken = true;
                for h in &mut e.halves {
                    if *h == HalfState::Unlent {
                        *h = HalfState::Done;
                    }
                }
                Plan {
                    position: Some(position),
                    copy_depth,
                    copy_color,
                }
            }
            None => Plan {
                position: None,
                copy_depth: true,
                copy_color: color.is_some(),
            },
        };
        if plan.position.is_none() {
            self.stats.fresh += 1;
        } else if plan.copy_depth || plan.copy_color {
            self.stats.split += 1;
        } else {
            self.stats.in_place += 1;
        }
        plan
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Plan {
    /// The pooled frame to publish, or None: a fresh one.
    position: Option<u64>,
    copy_depth: bool,
    copy_color: bool,
}

/// One stream's allocator: hands out its half of pooled frames.
struct HalfAllocator {
    inner: SharedInner,
    half: Half,
}

impl FrameAllocator for HalfAllocator {
    fn allocate(&self, size: usize) -> *mut u8 {
        lock(&self.inner).allocate(self.half, size)
    }
    fn free(&self, ptr: *mut u8) {
        lock(&self.inner).free(ptr)
    }
}

/// The pool of loaned frames handed to OpenNI2 (see the module docs). Owned by the thread
/// that owns the publisher the buffers come from.
pub struct PairPool<S: FrameBuffer> {
    inner: SharedInner,
    /// The loaned frame of every entry not taken.
    samples: HashMap<u64, S>,
    /// Loaned frames whose address OpenNI2 still holds from an earlier use.
    parked: Vec<S>,
    next_position: u64,
    capacity: usize,
    ahead: u64,
}

impl<S: FrameBuffer> PairPool<S> {
    /// A pool holding at most `capacity` loaned frames, keeping frames ready for `ahead`
    /// allocations past the leading stream's cursor.
    pub fn new(capacity: usize, ahead: usize) -> Self {
        PairPool {
            inner: Arc::new(Mutex::new(Inner {
                entries: BTreeMap::new(),
                lent: HashMap::new(),
                heap: HashMap::new(),
                cursor: [0, 0],
                generation: 0,
                closed: false,
                stats: PoolStats::default(),
            })),
            samples: HashMap::new(),
            parked: Vec::new(),
            next_position: 0,
            capacity: capacity.max(1),
            ahead: ahead.max(1) as u64,
        }
    }

    /// The depth and the colour stream's allocators (for
    /// [`super::openni_camera::OpenNiCamera::open_with_allocators`]).
    pub fn allocators(&self) -> (Arc<dyn FrameAllocator>, Arc<dyn FrameAllocator>) {
        let a = |half| -> Arc<dyn FrameAllocator> {
            Arc::new(HalfAllocator {
                inner: self.inner.clone(),
                half,
            })
        };
        (a(Half::Depth), a(Half::Color))
    }

    /// Loan frames (with `loan`) until the pool is ready `ahead` allocations past the leading
    /// cursor, or holds `capacity` frames, or `loan` gives none.
    pub fn refill(&mut self, mut loan: impl FnMut() -> Option<S>) {
        let (lo, hi) = {
            let i = lock(&self.inner);
            (i.cursor[0].min(i.cursor[1]), i.cursor[0].max(i.cursor[1]))
        };
        self.next_position = self.next_position.max(lo);
        let mut retry = std::mem::take(&mut self.parked);
        while self.next_position < hi + self.ahead {
            let s = match retry.pop() {
                Some(s) => s,
                None if self.samples.len() + self.parked.len() < self.capacity => match loan() {
                    Some(s) => s,
                    None => break,
                },
                None => break,
            };
            let base = s.frame_ptr() as usize;
            let mut i = lock(&self.inner);
            if i.lent.contains_key(&(base + DEPTH_OFFSET))
                || i.lent.contains_key(&(base + COLOR_OFFSET))
            {
                i.stats.parked += 1;
                drop(i);
                self.parked.push(s);
                continue;
            }
            i.entries.insert(
                self.next_position,
                Entry {
                    base,
                    halves: [HalfState::Unlent; 2],
                    taken: false,
                },
            );
            drop(i);
            self.samples.insert(self.next_position, s);
            self.next_position += 1;
        }
        self.parked.extend(retry);
    }

    /// Give back the frames no stream will use any more: taken ones OpenNI2 has released,
    /// and untaken ones both cursors have passed whose halves are not lent.
    pub fn reclaim(&mut self) {
        let mut done = Vec::new();
        {
            let mut i = lock(&self.inner);
            let lo = i.cursor[0].min(i.cursor[1]);
            i.entries.retain(|&p, e| {
                let keep = e.any_lent() || (!e.taken && p >= lo);
                if !keep && !e.taken {
                    done.push(p);
                }
                keep
            });
        }
        for p in done {
            self.samples.remove(&p);
        }
    }

    /// Publish a delivered pair: returns the frame that carries it (header written, pixels in
    /// place or copied) and the copies made. `fresh` loans a frame when neither half is
    /// usable. The pair is released before returning, so OpenNI2 no longer holds the
    /// returned frame's images.
    pub fn place(
        &mut self,
        pair: FramePair,
        mut header: FrameHeader,
        fresh: impl FnOnce() -> Option<S>,
    ) -> Result<(S, u32), PlaceError> {
        let depth = pair.depth.data_ptr() as usize;
        let color = pair.color.as_ref().map(|c| c.data_ptr() as usize);
        let plan = lock(&self.inner).plan(depth, color);
        let buf = match plan.position {
            Some(p) => self
                .samples
                .remove(&p)
                .expect("untaken entries hold a sample"),
            None => fresh().ok_or(PlaceError::NoFrame)?,
        };
        let dst = buf.frame_ptr();
        let n_depth = header.depth_width as usize * header.depth_height as usize;
        let n_color = header.color_width as usize * header.color_height as usize * 3;
        header.copies = (plan.copy_depth || plan.copy_color) as u32;
        // SAFETY: `dst` is a loaned frame we hold; the halves written are not lent to OpenNI2
        // (the plan only copies into halves that are free or claimed by this pair), and the
        // pair's own images, read here, are in other memory or not written.
        let copied = unsafe {
            (|| {
                if plan.copy_depth {
                    let d = std::slice::from_raw_parts_mut(
                        std::ptr::addr_of_mut!((*dst).depth) as *mut u16,
                        n_depth.min(MAX_PIXELS),
                    );
                    copy_frame_depth(&pair.depth, d)?;
                }
                if let (true, Some(c)) = (plan.copy_color, &pair.color) {
                    let d = std::slice::from_raw_parts_mut(
                        std::ptr::addr_of_mut!((*dst).color) as *mut u8,
                        n_color.min(COLOR_BYTES),
                    );
                    copy_frame_color(c, d);
                }
                std::ptr::addr_of_mut!((*dst).header).write(header);
                Ok::<(), CameraError>(())
            })()
        };
        // Release OpenNI2's frames before the sample can be sent (or given back on error).
        drop(pair);
        copied?;
        Ok((buf, header.copies))
    }

    /// From now on hand out heap buffers only (call before stopping the streams).
    pub fn close(&self) {
        lock(&self.inner).closed = true;
    }

    pub fn stats(&self) -> PoolStats {
        lock(&self.inner).stats
    }

    /// Heap buffers handed to OpenNI2 and not given back yet (0 once OpenNI2 shut down).
    pub fn heap_outstanding(&self) -> usize {
        lock(&self.inner).heap.len()
    }

    /// Loaned frames held (ready, waiting for a half, or parked).
    pub fn held(&self) -> usize {
        self.samples.len() + self.parked.len()
    }
}

/// Why a pair could not be placed.
#[derive(Debug, thiserror::Error)]
pub enum PlaceError {
    #[error("no shared-memory frame available to copy a split pair into")]
    NoFrame,
    #[error(transparent)]
    Camera(#[from] CameraError),
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Boxed(*mut RawFrame);
    impl Boxed {
        fn new() -> Boxed {
            Boxed(Box::into_raw(RawFrame::boxed_zeroed()))
        }
    }
    impl Drop for Boxed {
        fn drop(&mut self) {
            // SAFETY: from Box::into_raw, dropped once.
            drop(unsafe { Box::from_raw(self.0) });
        }
    }
    impl FrameBuffer for Boxed {
        fn frame_ptr(&self) -> *mut RawFrame {
            self.0
        }
    }

    fn pool() -> PairPool<Boxed> {
        PairPool::new(8, 3)
    }

    fn alloc(p: &PairPool<Boxed>, h: Half) -> usize {
        lock(&p.inner).allocate(
            h,
            if h == Half::Depth {
                320 * 240 * 2
            } else {
                320 * 240 * 3
            },
        ) as usize
    }

    fn is_pooled(p: &PairPool<Boxed>, a: usize) -> bool {
        lock(&p.inner).lent.contains_key(&a)
    }

    #[test]
    fn nth_depth_and_nth_colour_share_a_frame() {
        let mut p = pool();
        p.refill(|| Some(Boxed::new()));
        assert_eq!(p.held(), 3);
        let d0 = alloc(&p, Half::Depth);
        let d1 = alloc(&p, Half::Depth);
        let c0 = alloc(&p, Half::Color);
        assert_eq!(c0 - d0, COLOR_OFFSET - DEPTH_OFFSET, "same frame");
        assert!(is_pooled(&p, d1));
        let plan = lock(&p.inner).plan(d0, Some(c0));
        assert_eq!(
            plan,
            Plan {
                position: Some(0),
                copy_depth: false,
                copy_color: false
            }
        );
        // A taken frame is never lent again, and is reclaimed once OpenNI2 frees its halves.
        lock(&p.inner).free(d0 as *mut u8);
        lock(&p.inner).free(c0 as *mut u8);
        p.samples.remove(&0); // sent
        p.reclaim();
        assert!(!lock(&p.inner).entries.contains_key(&0));
        assert_eq!(p.stats().in_place, 1);
    }

    #[test]
    fn an_empty_pool_hands_out_heap_buffers_never_null() {
        let p = pool();
        let d = alloc(&p, Half::Depth);
        assert_ne!(d, 0);
        assert!(!is_pooled(&p, d));
        assert_eq!(p.stats().heap, 1);
        lock(&p.inner).free(d as *mut u8);
        assert!(lock(&p.inner).heap.is_empty());
        // Too big for the half: heap as well.
        let big = lock(&p.inner).allocate(Half::Depth, DEPTH_BYTES + 2) as usize;
        assert!(!is_pooled(&p, big));
        lock(&p.inner).free(big as *mut u8);
    }

    #[test]
    fn split_pair_copies_into_the_depths_frame_and_realigns() {
        let mut p = PairPool::<Boxed>::new(8, 4);
        p.refill(|| Some(Boxed::new()));
        // Colour lost an allocation: its frame k sits one position ahead of depth's frame k.
        let lost = alloc(&p, Half::Color); // position 0, never delivered
        lock(&p.inner).free(lost as *mut u8);
        let d = alloc(&p, Half::Depth); // position 0
        let c = alloc(&p, Half::Color); // position 1
        let plan = lock(&p.inner).plan(d, Some(c));
        assert_eq!(
            plan,
            Plan {
                position: Some(0),
                copy_depth: false,
                copy_color: true
            }
        );
        assert_eq!(p.stats().realigned, 1);
        // After realigning, the next depth and colour share a frame again.
        let d2 = alloc(&p, Half::Depth);
        let c2 = alloc(&p, Half::Color);
        assert_eq!(c2 - d2, COLOR_OFFSET - DEPTH_OFFSET);
        let plan = lock(&p.inner).plan(d2, Some(c2));
        assert_eq!((plan.copy_depth, plan.copy_color), (false, false));
        // A split of halves handed out before that realignment does not shift again.
        let cursor = lock(&p.inner).cursor;
        let d3 = alloc(&p, Half::Depth); // position 3, current generation
        lock(&p.inner).free(d3 as *mut u8);
        let _ = lock(&p.inner).plan(d, Some(c));
        assert_eq!(p.stats().realigned, 1);
        assert_eq!(lock(&p.inner).cursor, [cursor[0] + 1, cursor[1]]);
    }

    #[test]
    fn split_pair_uses_the_colour_frame_when_the_depth_frames_colour_is_busy() {
        let mut p = PairPool::<Boxed>::new(8, 4);
        p.refill(|| Some(Boxed::new()));
        let c0 = alloc(&p, Half::Color); // position 0, still held by OpenNI2
        let c1 = alloc(&p, Half::Color); // position 1
        let d_heap = {
            // depth frame went to the heap (pool closed for a moment)
            lock(&p.inner).closed = true;
            let d = alloc(&p, Half::Depth);
            lock(&p.inner).closed = false;
            d
        };
        assert!(!is_pooled(&p, d_heap));
        let plan = lock(&p.inner).plan(d_heap, Some(c1));
        assert_eq!(
            plan,
            Plan {
                position: Some(1),
                copy_depth: true,
                copy_color: false
            }
        );
        // Neither usable (colour's frame taken now, depth in the heap): a fresh frame, both copied.
        let plan = lock(&p.inner).plan(d_heap, Some(c1));
        assert_eq!(
            plan,
            Plan {
                position: None,
                copy_depth: true,
                copy_color: true
            }
        );
        assert!(is_pooled(&p, c0));
        assert_eq!(p.stats().fresh, 1);
    }

    #[test]
    fn frames_still_held_by_openni_are_parked_not_reused() {
        let mut p = PairPool::<Boxed>::new(4, 1);
        let first = Boxed::new();
        let addr = first.0;
        let mut given = Some(first);
        p.refill(|| given.take());
        let d = alloc(&p, Half::Depth);
        let c = alloc(&p, Half::Color);
        let _ = lock(&p.inner).plan(d, Some(c));
        // "Sent", but OpenNI2 still holds the depth half; the same memory is loaned again.
        let sent = p.samples.remove(&0).unwrap();
        lock(&p.inner).free(c as *mut u8);
        p.reclaim();
        let again = Boxed(sent.0);
        std::mem::forget(sent);
        let mut given = Some(again);
        p.refill(|| given.take());
        assert_eq!(p.parked.len(), 1, "address still lent: parked");
        assert_eq!(p.stats().parked, 1);
        lock(&p.inner).free(d as *mut u8);
        p.refill(|| None);
        assert!(p.parked.is_empty());
        assert_eq!(p.samples.values().next().unwrap().0, addr);
    }

    #[test]
    fn untaken_frames_are_reclaimed_once_both_cursors_pass() {
        let mut p = PairPool::<Boxed>::new(8, 2);
        p.refill(|| Some(Boxed::new()));
        let d = alloc(&p, Half::Depth);
        let c = alloc(&p, Half::Color);
        // Both dropped by OpenNI2 (newest-frame replacement), never delivered.
        lock(&p.inner).free(d as *mut u8);
        p.reclaim();
        assert!(lock(&p.inner).entries.contains_key(&0), "colour still lent");
        lock(&p.inner).free(c as *mut u8);
        p.reclaim();
        assert!(!lock(&p.inner).entries.contains_key(&0));
        assert!(!p.samples.contains_key(&0));
        p.refill(|| Some(Boxed::new()));
        assert_eq!(p.held(), 2);
    }
}
