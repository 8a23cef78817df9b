//! The iceoryx2 service type of the hfpc bus: iceoryx2's own `ipc::Service` in everything that
//! lives in shared memory or in the file system, with the process-local handles served from a
//! per-thread cache instead of the heap.
//!
//! iceoryx2 0.10 keeps one reference-counted, process-local handle per port and per loaned
//! sample (`Service::ArcThreadSafetyPolicy`; `ipc::Service` uses `SingleThreaded`, an
//! `Rc`). Every `loan` (and so every `send_copy`) creates one and frees it when the sample is
//! sent: one heap allocation per published sample. An allocation in a real-time period can take
//! the allocator's lock or fault in a page, both unbounded in time, and each process of the bus
//! publishes every period. [`PooledIpc`] is `ipc::Service` with that one policy replaced by
//! [`Pooled`], a single-threaded counted handle whose blocks are kept on a free list of the
//! thread that freed them: after the first period every loan reuses the block of the sample
//! sent before it, and a cycle allocates nothing (`tests/service_no_alloc.rs`).
//!
//! The shared-memory side is untouched: static and dynamic storage, payload segments, the
//! zero-copy connection, events and monitoring are `ipc::Service`'s types, named by the same
//! configuration, so a process built on plain `ipc::Service` (a hardware driver, a tool in
//! another language) opens and uses hfpc's services unchanged
//! (`tests::a_plain_ipc_node_talks_to_a_pooled_one` in one process; `tests/bus_python.rs`
//! with a Python process on `iox2.ServiceType.Ipc`). The type name of the service appears
//! only in iceoryx2's log messages.
//!
//! Written here because iceoryx2 offers only `SingleThreaded` (`Rc`) and `MutexProtected`
//! (`Arc` + mutex), both heap-allocated per handle, and no general-purpose pool crate fits a
//! trait whose value type varies per port: this is a size-class free list of a few lines.

use core::alloc::Layout;
use core::cell::Cell;
use core::fmt::Debug;
use core::marker::PhantomData;
use core::ops::Deref;
use core::ptr::NonNull;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::arc_sync_policy::{ArcSyncPolicy, ArcSyncPolicyCreationError, LockGuard};
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::{
    bag, dynamic_storage, event, hash, monitoring, reactor, resizable_shared_memory, serialize,
    shared_memory, static_storage, zero_copy_connection,
};

/// iceoryx2's inter-process service with pooled process-local handles (module docs).
#[derive(Debug, Clone)]
pub struct PooledIpc {}

impl iceoryx2::service::Service for PooledIpc {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    type Event = event::recommended::Ipc;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = Pooled<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<PooledIpc> for PooledIpc {}

/// Blocks of 64 B · 2^k, k < `CLASSES`, all aligned to a cache line (64 B covers every handle
/// iceoryx2 0.10 keeps; larger or stricter ones go to the heap as they come).
const CLASSES: usize = 8;
const MIN_SHIFT: u32 = 6;
const BLOCK_ALIGN: usize = 64;

/// A free block: its first word links to the next free block of its class.
struct FreeBlock {
    next: *mut FreeBlock,
}

/// The calling thread's free lists, one per class. Returned to the heap when the thread ends.
struct FreeLists([Cell<*mut FreeBlock>; CLASSES]);

impl Drop for FreeLists {
    fn drop(&mut self) {
        for (class, head) in self.0.iter().enumerate() {
            let mut block = head.replace(core::ptr::null_mut());
            while !block.is_null() {
                // SAFETY: every block on a list was allocated with its class's layout and is
                // free (owned by the list alone).
                unsafe {
                    let next = (*block).next;
                    std::alloc::dealloc(block.cast(), class_layout(class));
                    block = next;
                }
            }
        }
    }
}

thread_local! {
    static FREE: FreeLists = const {
        FreeLists([const { Cell::new(core::ptr::null_mut()) }; CLASSES])
    };
}

fn class_of(layout: Layout) -> Option<usize> {
    if layout.align() > BLOCK_ALIGN {
        return None;
    }
    let size = layout
        .size()
        .max(1 << MIN_SHIFT)
        .checked_next_power_of_two()?;
    let class = (size.trailing_zeros() - MIN_SHIFT) as usize;
    (class < CLASSES).then_some(class)
}

fn class_layout(class: usize) -> Layout {
    // 64 B · 2^class with class < 8 is a valid size for a 64 B alignment.
    Layout::from_size_align(1 << (MIN_SHIFT as usize + class), BLOCK_ALIGN)
        .unwrap_or_else(|_| unreachable!("block classes are small powers of two"))
}

/// A block for `layout`: the last one freed on this thread in its class, else from the heap.
fn take_block(layout: Layout) -> Option<NonNull<u8>> {
    let Some(class) = class_of(layout) else {
        // SAFETY: `layout` has a non-zero size (a counted handle is never zero-sized).
        return NonNull::new(unsafe { std::alloc::alloc(layout) });
    };
    let cached = FREE
        .try_with(|lists| {
            let head = lists.0[class].get();
            if head.is_null() {
                return None;
            }
            // SAFETY: a non-null head is a free block of this class.
            lists.0[class].set(unsafe { (*head).next });
            NonNull::new(head.cast::<u8>())
        })
        .ok()
        .flatten();
    // SAFETY: class layouts have non-zero sizes.
    cached.or_else(|| NonNull::new(unsafe { std::alloc::alloc(class_layout(class)) }))
}

/// Return a block taken with `layout` to this thread's free list (to the heap once the thread's
/// lists are gone, at its exit).
///
/// # Safety
/// `block` came from [`take_block`] with the same `layout` and is no longer used.
unsafe fn give_block(block: NonNull<u8>, layout: Layout) {
    let Some(class) = class_of(layout) else {
        unsafe { std::alloc::dealloc(block.as_ptr(), layout) };
        return;
    };
    let free = block.as_ptr().cast::<FreeBlock>();
    let kept = FREE.try_with(|lists| {
        // SAFETY: the block is at least 64 B, 64 B aligned, and no longer used.
        unsafe {
            free.write(FreeBlock {
                next: lists.0[class].get(),
            })
        };
        lists.0[class].set(free);
    });
    if kept.is_err() {
        unsafe { std::alloc::dealloc(block.as_ptr(), class_layout(class)) };
    }
}

struct Counted<T> {
    count: Cell<usize>,
    value: T,
}

/// A single-threaded counted handle (as `Rc`) whose block comes from the thread's free lists.
/// Neither `Send` nor `Sync`, as iceoryx2's `SingleThreaded` policy.
pub struct Pooled<T> {
    ptr: NonNull<Counted<T>>,
    _owns: PhantomData<Counted<T>>,
    _single_threaded: PhantomData<*const ()>,
}

impl<T> Pooled<T> {
    fn counted(&self) -> &Counted<T> {
        // SAFETY: the block lives while a handle counts it.
        unsafe { self.ptr.as_ref() }
    }

    fn release(&mut self) {
        let c = self.counted();
        let left = c.count.get() - 1;
        c.count.set(left);
        if left == 0 {
            // SAFETY: this was the last handle: the value is dropped once, then its block is
            // returned with the layout it was taken with.
            unsafe {
                core::ptr::drop_in_place(&raw mut (*self.ptr.as_ptr()).value);
                give_block(self.ptr.cast(), Layout::new::<Counted<T>>());
            }
        }
    }
}

impl<T> Clone for Pooled<T> {
    fn clone(&self) -> Self {
        let c = self.counted();
        // As `Rc`: a count that would wrap cannot be reached by leaks alone; stop, do not wrap.
        let Some(count) = c.count.get().checked_add(1) else {
            std::process::abort()
        };
        c.count.set(count);
        Pooled {
            ptr: self.ptr,
            _owns: PhantomData,
            _single_threaded: PhantomData,
        }
    }
}

impl<T> Drop for Pooled<T> {
    fn drop(&mut self) {
        self.release();
    }
}

impl<T: Debug> Debug for Pooled<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Pooled")
            .field("value", &self.counted().value)
            .finish()
    }
}

impl<T: Abandonable> Abandonable for Pooled<T> {
    unsafe fn abandon_in_place(this: NonNull<Self>) {
        // As iceoryx2's `SingleThreaded`: the last handle abandons the value in place (and its
        // block with it); any other handle only gives up its count.
        let handle = unsafe { this.as_ref() };
        if handle.counted().count.get() == 1 {
            unsafe {
                T::abandon_in_place(NonNull::new_unchecked(
                    &raw mut (*handle.ptr.as_ptr()).value,
                ))
            };
        } else {
            unsafe { core::ptr::drop_in_place(this.as_ptr()) };
        }
    }
}

/// Access to a [`Pooled`] value (single-threaded: a borrow, no lock).
pub struct Guard<'parent, T> {
    value: &'parent T,
}

impl<T> Deref for Guard<'_, T> {
    type Target = T;

    fn deref(&self) -> &T {
        self.value
    }
}

impl<'parent, T: Send + Abandonable> LockGuard<'parent, T> for Guard<'parent, T> {}

impl<T: Send + Debug + Abandonable> ArcSyncPolicy<T> for Pooled<T> {
    type LockGuard<'parent>
        = Guard<'parent, T>
    where
        Self: 'parent,
        T: 'parent;

    fn new(value: T) -> Result<Self, ArcSyncPolicyCreationError> {
        let block = take_block(Layout::new::<Counted<T>>())
            .ok_or(ArcSyncPolicyCreationError::InsufficientResources)?;
        let ptr = block.cast::<Counted<T>>();
        // SAFETY: the block is free and large and aligned enough for `Counted<T>`.
        unsafe {
            ptr.as_ptr().write(Counted {
                count: Cell::new(1),
                value,
            })
        };
        Ok(Pooled {
            ptr,
            _owns: PhantomData,
            _single_threaded: PhantomData,
        })
    }

    fn lock(&self) -> Self::LockGuard<'_> {
        Guard {
            value: &self.counted().value,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ports::{create_node, iceoryx_config};
    use iceoryx2::prelude::*;
    use std::rc::Rc;

    /// A value that counts its drops and abandons.
    #[derive(Debug)]
    struct Probe {
        drops: Rc<Cell<u32>>,
        abandons: Rc<Cell<u32>>,
        _payload: [u64; 4],
    }

    // SAFETY: only ever used on the test's own thread; `Send` is a bound of the policy trait.
    unsafe impl Send for Probe {}

    impl Drop for Probe {
        fn drop(&mut self) {
            self.drops.set(self.drops.get() + 1);
        }
    }

    impl Abandonable for Probe {
        unsafe fn abandon_in_place(this: NonNull<Self>) {
            let p = unsafe { this.as_ref() };
            p.abandons.set(p.abandons.get() + 1);
        }
    }

    /// A value of another size class than [`Probe`].
    #[derive(Debug)]
    struct Wide {
        _bytes: [u8; 300],
    }

    impl Abandonable for Wide {
        unsafe fn abandon_in_place(_: NonNull<Self>) {}
    }

    fn probe(drops: &Rc<Cell<u32>>, abandons: &Rc<Cell<u32>>) -> Probe {
        Probe {
            drops: drops.clone(),
            abandons: abandons.clone(),
            _payload: [0; 4],
        }
    }

    /// A handle freed on this thread gives its block to the next one of its size; clones share
    /// the value, which is dropped once, when the last handle goes; abandoning the last handle
    /// abandons the value instead of dropping it.
    #[test]
    fn handles_reuse_blocks_and_drop_their_value_once() {
        let (drops, abandons) = (Rc::new(Cell::new(0)), Rc::new(Cell::new(0)));
        let first = Pooled::new(probe(&drops, &abandons)).unwrap();
        let block = first.ptr.cast::<u8>();
        let second = first.clone();
        assert_eq!(second.ptr, first.ptr);
        assert_eq!(first.lock().drops.get(), 0);
        drop(first);
        assert_eq!(drops.get(), 0, "a clone still holds the value");
        drop(second);
        assert_eq!(drops.get(), 1);

        let third = Pooled::new(probe(&drops, &abandons)).unwrap();
        assert_eq!(third.ptr.cast::<u8>(), block, "the freed block is reused");
        assert_eq!(block.as_ptr() as usize % BLOCK_ALIGN, 0);

        // A handle of another size class takes another block.
        let other = Pooled::new(Wide { _bytes: [0; 300] }).unwrap();
        assert_ne!(other.ptr.cast::<u8>(), block);
        drop(other);

        let clone = third.clone();
        // SAFETY: `clone` is valid and forgotten right after.
        unsafe { Abandonable::abandon_in_place(NonNull::from(&clone)) };
        core::mem::forget(clone);
        assert_eq!((drops.get(), abandons.get()), (1, 0), "one handle is left");
        // Abandoned: the value is neither dropped nor freed, and its block stays taken.
        third.abandon();
        assert_eq!((drops.get(), abandons.get()), (1, 1));
    }

    /// Many handles of three classes and of the heap, live at once and freed in a scrambled
    /// order, keep their values: no block is handed out twice while in use, and each value is
    /// dropped once. Under valgrind's memcheck these tests make no invalid access, and the one
    /// block lost is the abandoned one below, left as `SingleThreaded` leaves its `Rc`.
    #[test]
    fn interleaved_handles_keep_their_values() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static DROPS: AtomicUsize = AtomicUsize::new(0);
        #[derive(Debug)]
        struct Value<const N: usize>([u64; N]);
        impl<const N: usize> Drop for Value<N> {
            fn drop(&mut self) {
                DROPS.fetch_add(1, Ordering::Relaxed);
            }
        }
        impl<const N: usize> Abandonable for Value<N> {
            unsafe fn abandon_in_place(_: NonNull<Self>) {}
        }
        /// Handles of one size, each with the tag its value was filled with.
        struct Live<const N: usize>(Vec<(u64, Pooled<Value<N>>)>);
        impl<const N: usize> Live<N> {
            fn add(&mut self, tag: u64) {
                self.0.push((tag, Pooled::new(Value([tag; N])).unwrap()));
            }
            /// Drop about a third, picked by `salt`, the others cloned and the clones dropped.
            fn thin(&mut self, salt: usize) {
                drop(self.0.iter().map(|(_, h)| h.clone()).collect::<Vec<_>>());
                let mut i = 0;
                self.0.retain(|_| {
                    i += 1;
                    !(i * 37 + salt).is_multiple_of(3)
                });
            }
            fn check(&self) {
                for (tag, h) in &self.0 {
                    assert!(h.lock().0.iter().all(|t| t == tag), "value {tag} intact");
                }
            }
        }
        // 32 B, 160 B, 800 B and (past the largest class, from the heap) 8.8 kB.
        let (mut a, mut b, mut c, mut d) = (
            Live::<4>(vec![]),
            Live::<20>(vec![]),
            Live::<100>(vec![]),
            Live::<1100>(vec![]),
        );
        let start = DROPS.load(Ordering::Relaxed);
        for round in 0..3 {
            for k in 0..64 {
                let tag = round as u64 * 1000 + k;
                a.add(tag);
                b.add(tag + 1);
                c.add(tag + 2);
                d.add(tag + 3);
            }
            a.thin(round);
            b.thin(round + 1);
            c.thin(round + 2);
            d.thin(round);
            a.check();
            b.check();
            c.check();
            d.check();
        }
        let live = a.0.len() + b.0.len() + c.0.len() + d.0.len();
        assert_eq!(DROPS.load(Ordering::Relaxed) - start, 3 * 64 * 4 - live);
        drop((a, b, c, d));
        assert_eq!(DROPS.load(Ordering::Relaxed) - start, 3 * 64 * 4);
    }

    /// Sizes map to the smallest class that holds them; larger or over-aligned layouts have
    /// none (they go to the heap).
    #[test]
    fn layouts_map_to_the_smallest_class_that_holds_them() {
        let class = |size, align| class_of(Layout::from_size_align(size, align).unwrap());
        assert_eq!(class(1, 1), Some(0));
        assert_eq!(class(64, 8), Some(0));
        assert_eq!(class(65, 8), Some(1));
        assert_eq!(class(8192, 64), Some(7));
        assert_eq!(class(8193, 8), None);
        assert_eq!(class(64, 128), None);
    }

    /// hfpc's `PooledIpc` and iceoryx2's plain `ipc::Service` are the same services on the
    /// wire: a plain publisher and notifier reach a pooled subscriber and listener, and back.
    #[test]
    fn a_plain_ipc_node_talks_to_a_pooled_one() {
        let prefix = format!("hfpc_test_{}_plain", std::process::id());
        let cfg = iceoryx_config(Some(&prefix)).unwrap();
        let pooled = create_node("hfpc-test-pooled", Some(&prefix)).unwrap();
        let plain = NodeBuilder::new()
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .unwrap();
        let name = ServiceName::new("test/plain/value").unwrap();
        let event_name = ServiceName::new("test/plain/value").unwrap();

        let pooled_svc = pooled
            .service_builder(&name)
            .publish_subscribe::<u64>()
            .open_or_create()
            .unwrap();
        let plain_svc = plain
            .service_builder(&name)
            .publish_subscribe::<u64>()
            .open()
            .unwrap();
        let pooled_event = pooled
            .service_builder(&event_name)
            .event()
            .open_or_create()
            .unwrap();
        let plain_event = plain.service_builder(&event_name).event().open().unwrap();

        // plain → pooled
        let plain_pub = plain_svc.publisher_builder().create().unwrap();
        let pooled_sub = pooled_svc.subscriber_builder().create().unwrap();
        let plain_notifier = plain_event.notifier_builder().create().unwrap();
        let pooled_listener = pooled_event.listener_builder().create().unwrap();
        plain_pub.send_copy(41).unwrap();
        plain_notifier.notify().unwrap();
        assert_eq!(pooled_sub.receive().unwrap().map(|s| *s), Some(41));
        let mut events = 0;
        pooled_listener.try_wait(|_| events += 1).unwrap();
        assert_eq!(events, 1);

        // pooled → plain
        drop(plain_pub);
        let pooled_pub = pooled_svc.publisher_builder().create().unwrap();
        let plain_sub = plain_svc.subscriber_builder().create().unwrap();
        let pooled_notifier = pooled_event.notifier_builder().create().unwrap();
        let plain_listener = plain_event.listener_builder().create().unwrap();
        let sample = pooled_pub.loan_uninit().unwrap().write_payload(42);
        sample.send().unwrap();
        pooled_notifier.notify().unwrap();
        assert_eq!(plain_sub.receive().unwrap().map(|s| *s), Some(42));
        let mut events = 0;
        plain_listener.try_wait(|_| events += 1).unwrap();
        assert_eq!(events, 1);
    }
}
