//! The pass abstraction. Every GPU pass of a frame implements [`Pass`]: its
//! name, the buffers and images it reads and writes ([`Pass::io`]), and how
//! it records its commands. [`FrameGraph::run`] records passes in the order
//! they are given and, from their declarations, places everything that
//! happens *between* passes in one place:
//!
//! * the barriers: a memory dependency from the earlier writes (and, for a
//!   write, the earlier reads) of each declared resource to this pass's
//!   stages, and the image layout transitions each declared use asks for;
//! * the GPU timestamps, one scope per pass under its name;
//! * the NaN/Inf check ([`FiniteCheckPass`]), over the outputs the passes
//!   declare as checked.
//!
//! Barriers *inside* a pass (between the dispatches of one multi-dispatch
//! pass, e.g. the layers of f3D) stay with the pass: they order its own
//! steps, which no declaration outside it can see.

pub mod finite_check;

pub use finite_check::{CheckedBuffer, CheckedImage, FiniteCheckPass, Items};

use crate::gpu::{Buffer, Context, GpuTimer, Image, Transition};
use ash::vk;
use std::collections::HashMap;

/// How a pass uses a resource.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read by compute shaders (storage buffer or storage image).
    ComputeRead,
    /// Sampled by compute shaders (a combined image sampler).
    ComputeSampled,
    /// Written (and possibly read) by compute shaders.
    ComputeWrite,
    /// Indirect dispatch arguments.
    Indirect,
    /// Source of a copy.
    TransferRead,
    /// Destination of a copy, fill or update.
    TransferWrite,
    /// A colour attachment of dynamic rendering (cleared or loaded, stored).
    ColorAttachment,
    /// A depth attachment of dynamic rendering.
    DepthAttachment,
    /// Handed to the presentation engine (a swapchain image's last use).
    Present,
}

impl Access {
    fn stage(self) -> vk::PipelineStageFlags2 {
        use vk::PipelineStageFlags2 as S;
        match self {
            Access::ComputeRead | Access::ComputeSampled | Access::ComputeWrite => {
                S::COMPUTE_SHADER
            }
            Access::Indirect => S::DRAW_INDIRECT,
            Access::TransferRead | Access::TransferWrite => S::TRANSFER,
            Access::ColorAttachment => S::COLOR_ATTACHMENT_OUTPUT,
            Access::DepthAttachment => S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            // The present waits on a semaphore signalled after the work.
            Access::Present => S::BOTTOM_OF_PIPE,
        }
    }

    fn flags(self) -> vk::AccessFlags2 {
        use vk::AccessFlags2 as A;
        match self {
            Access::ComputeRead => A::SHADER_STORAGE_READ,
            Access::ComputeSampled => A::SHADER_SAMPLED_READ,
            Access::ComputeWrite => A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
            Access::Indirect => A::INDIRECT_COMMAND_READ,
            Access::TransferRead => A::TRANSFER_READ,
            Access::TransferWrite => A::TRANSFER_WRITE,
            Access::ColorAttachment => A::COLOR_ATTACHMENT_READ | A::COLOR_ATTACHMENT_WRITE,
            Access::DepthAttachment => {
                A::DEPTH_STENCIL_ATTACHMENT_READ | A::DEPTH_STENCIL_ATTACHMENT_WRITE
            }
            Access::Present => A::NONE,
        }
    }

    fn writes(self) -> bool {
        matches!(
            self,
            Access::ComputeWrite
                | Access::TransferWrite
                | Access::ColorAttachment
                | Access::DepthAttachment
        )
    }

    /// The only write accesses in these flags.
    fn write_flags(self) -> vk::AccessFlags2 {
        use vk::AccessFlags2 as A;
        self.flags()
            & (A::SHADER_STORAGE_WRITE
                | A::TRANSFER_WRITE
                | A::COLOR_ATTACHMENT_WRITE
                | A::DEPTH_STENCIL_ATTACHMENT_WRITE)
    }
}

/// What happens to an image's old contents at its first use in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Contents {
    /// Kept: the image rests in the declared layout between frames.
    Keep,
    /// Overwritten whole (a clear or a full write): the first transition
    /// of the frame starts from UNDEFINED.
    Discard,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Key {
    Buffer(vk::Buffer),
    Image(vk::Image),
}

struct ImageUse {
    image: vk::Image,
    range: vk::ImageSubresourceRange,
    layout: vk::ImageLayout,
    contents: Contents,
}

pub struct Use {
    key: Key,
    access: Access,
    image: Option<ImageUse>,
}

impl Use {
    /// A use of buffer `buffer` (tests of the tracker).
    pub fn buffer(buffer: vk::Buffer, access: Access) -> Use {
        Use {
            key: Key::Buffer(buffer),
            access,
            image: None,
        }
    }

    /// A use of colour image `image` in `layout` (tests of the tracker).
    pub fn image(
        image: vk::Image,
        access: Access,
        layout: vk::ImageLayout,
        contents: Contents,
    ) -> Use {
        Use {
            key: Key::Image(image),
            access,
            image: Some(ImageUse {
                image,
                range: crate::gpu::color_range(),
                layout,
                contents,
            }),
        }
    }
}

/// A pass's declarations: the resources it reads and writes, and which of
/// its outputs the NaN/Inf check covers.
#[derive(Default)]
pub struct PassIo {
    uses: Vec<Use>,
    checked_buffers: Vec<CheckedBuffer>,
    checked_images: Vec<CheckedImage>,
    counts: Option<(vk::Buffer, u64)>,
}

impl PassIo {
    pub fn buffer(&mut self, buffer: &Buffer, access: Access) -> &mut Self {
        self.raw_buffer(buffer.buffer, access)
    }

    /// [`Self::buffer`] by handle.
    pub fn raw_buffer(&mut self, buffer: vk::Buffer, access: Access) -> &mut Self {
        self.uses.push(Use {
            key: Key::Buffer(buffer),
            access,
            image: None,
        });
        self
    }

    /// An image read in `layout` (its contents are kept, as a read needs).
    pub fn image_read(
        &mut self,
        image: &Image,
        access: Access,
        layout: vk::ImageLayout,
    ) -> &mut Self {
        self.image(image, access, layout, Contents::Keep)
    }

    /// An image used in `layout` (compute and transfer uses: GENERAL).
    pub fn image(
        &mut self,
        image: &Image,
        access: Access,
        layout: vk::ImageLayout,
        contents: Contents,
    ) -> &mut Self {
        self.raw_image(image.image, image.full_range(), access, layout, contents)
    }

    /// [`Self::image`] by handle.
    pub fn raw_image(
        &mut self,
        image: vk::Image,
        range: vk::ImageSubresourceRange,
        access: Access,
        layout: vk::ImageLayout,
        contents: Contents,
    ) -> &mut Self {
        self.uses.push(Use {
            key: Key::Image(image),
            access,
            image: Some(ImageUse {
                image,
                range,
                layout,
                contents,
            }),
        });
        self
    }

    /// The NaN/Inf check covers `buffer` (`words_per_item` f32 per item).
    pub fn check_buffer(&mut self, name: &str, buffer: &Buffer, words_per_item: u32, items: Items) {
        self.checked_buffers.push(CheckedBuffer {
            name: name.to_string(),
            buffer: buffer.buffer,
            size: buffer.size,
            words_per_item,
            items,
        });
    }

    /// The NaN/Inf check covers `image` (RGBA32F, GENERAL), reported as `name`.
    pub fn check_image(&mut self, name: &str, image: &Image) {
        self.checked_images.push(CheckedImage {
            name: name.to_string(),
            image: image.image,
            extent: image.extent,
            aspect: image.aspect(),
        });
    }

    /// The point-set counts that [`Items::Set`] refers to.
    pub fn set_counts(&mut self, counts: &Buffer) {
        self.counts = Some((counts.buffer, counts.size));
    }
}

/// Timing sub-scopes a pass may open inside its own scope (e.g. one per
/// layer of f3D).
pub struct Scopes<'a> {
    timer: Option<&'a mut GpuTimer>,
}

impl Scopes<'_> {
    /// Opens scope `name` (closing the open one).
    pub fn begin(&mut self, cmd: vk::CommandBuffer, name: &'static str) {
        if let Some(t) = self.timer.as_deref_mut() {
            t.begin(cmd, name);
        }
    }
}

/// One GPU pass. `A`: what the pass needs from the frame to record (its
/// per-frame arguments); one struct may implement several passes.
pub trait Pass<A: ?Sized = ()> {
    /// The name in timing output (and validation messages of its objects).
    fn name(&self, args: &A) -> &'static str;

    /// The resources the pass reads and writes this frame.
    fn io(&self, args: &A, io: &mut PassIo);

    /// Records the pass's commands (no barriers before its first command
    /// or after its last: the graph places those).
    fn record(&mut self, cmd: vk::CommandBuffer, args: &A, scopes: &mut Scopes<'_>);

    /// Whether the graph times the pass as its own scope. False: the pass
    /// opens its own sub-scopes, or is not timed at all.
    fn timed(&self, _args: &A) -> bool {
        true
    }
}

/// A pass that is never timed (readbacks, presentation: not part of the
/// frame's cost) and has one name; it is a [`Pass`] through the impl below.
pub trait UntimedPass<A: ?Sized = ()> {
    /// [`Pass::name`].
    const NAME: &'static str;

    /// [`Pass::io`].
    fn io(&self, args: &A, io: &mut PassIo);

    /// [`Pass::record`] (no timer scopes to open).
    fn record(&mut self, cmd: vk::CommandBuffer, args: &A);
}

impl<A: ?Sized, T: UntimedPass<A>> Pass<A> for T {
    fn name(&self, _: &A) -> &'static str {
        T::NAME
    }

    fn io(&self, args: &A, io: &mut PassIo) {
        UntimedPass::io(self, args, io);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, args: &A, _: &mut Scopes<'_>) {
        UntimedPass::record(self, cmd, args);
    }

    fn timed(&self, _: &A) -> bool {
        false
    }
}

#[derive(Default, Clone, Copy)]
struct State {
    /// The last write's stages and accesses, until a barrier has made it
    /// visible to every later use.
    write: Option<(vk::PipelineStageFlags2, vk::AccessFlags2)>,
    /// Stages and accesses the last write was made visible to.
    visible: (vk::PipelineStageFlags2, vk::AccessFlags2),
    /// Stages that read since the last write (a write waits for them).
    reads: vk::PipelineStageFlags2,
    layout: Option<vk::ImageLayout>,
}

/// Records the passes of one command buffer (see the module doc).
pub struct FrameGraph<'t> {
    device: ash::Device,
    /// None: no timing (tests that run a pass alone).
    timer: Option<&'t mut GpuTimer>,
    tracker: Tracker,
    /// Passes of the second side of a split comparison: timed under their
    /// aliases, and their outputs' checks are not collected (the check's
    /// slots hold one method's buffers) except images, renamed.
    second_side: Option<&'static [(&'static str, &'static str)]>,
    checked_buffers: Vec<CheckedBuffer>,
    checked_images: Vec<CheckedImage>,
    counts: Option<(vk::Buffer, u64)>,
    barriers: u32,
}

impl<'t> FrameGraph<'t> {
    /// Starts a command buffer's passes: resets the timer's queries and
    /// orders everything earlier on the queue (the previous frame's readers
    /// and writers of the same resources) before them.
    pub fn begin(
        ctx: &Context,
        cmd: vk::CommandBuffer,
        mut timer: Option<&'t mut GpuTimer>,
    ) -> Self {
        if let Some(t) = timer.as_deref_mut() {
            t.begin_frame(cmd);
        }
        let device = ctx.device.clone();
        crate::gpu::memory_barrier(
            &device,
            cmd,
            vk::PipelineStageFlags2::ALL_COMMANDS,
            vk::AccessFlags2::MEMORY_WRITE,
            vk::PipelineStageFlags2::ALL_COMMANDS,
            vk::AccessFlags2::MEMORY_READ | vk::AccessFlags2::MEMORY_WRITE,
        );
        FrameGraph {
            device,
            timer,
            tracker: Tracker::default(),
            second_side: None,
            checked_buffers: Vec::new(),
            checked_images: Vec::new(),
            counts: None,
            barriers: 0,
        }
    }

    /// Runs the following passes as the second side of a split comparison
    /// (`aliases`: their timing names), or as the first (None).
    pub fn set_second_side(&mut self, aliases: Option<&'static [(&'static str, &'static str)]>) {
        self.second_side = aliases;
        if let Some(t) = self.timer.as_deref_mut() {
            t.set_aliases(aliases);
        }
    }

    /// Records `pass`: the barriers its declarations need, its timing
    /// scope, its commands.
    pub fn run<A: ?Sized, P: Pass<A> + ?Sized>(
        &mut self,
        cmd: vk::CommandBuffer,
        pass: &mut P,
        args: &A,
    ) {
        let mut io = PassIo::default();
        pass.io(args, &mut io);
        self.cmd_barriers(cmd, &io.uses);
        self.collect_checks(io);
        if let Some(t) = self.timer.as_deref_mut() {
            if pass.timed(args) {
                t.begin(cmd, pass.name(args));
            } else {
                t.end(cmd);
            }
        }
        let timer = self.timer.as_deref_mut();
        pass.record(cmd, args, &mut Scopes { timer });
    }

    /// Collects the checks `pass` declares without recording it: its
    /// outputs, written by an earlier frame, are still valid (a pass the
    /// frame skips because its inputs did not change).
    pub fn declare<A: ?Sized, P: Pass<A> + ?Sized>(&mut self, pass: &P, args: &A) {
        let mut io = PassIo::default();
        pass.io(args, &mut io);
        self.collect_checks(io);
    }

    /// The checks declared so far (for the check pass itself).
    pub fn checks(&self) -> DeclaredChecks {
        DeclaredChecks {
            buffers: self.checked_buffers.clone(),
            images: self.checked_images.clone(),
            counts: self.counts,
        }
    }

    /// Ends the passes: every write visible to later commands of any stage
    /// and to the host (readbacks, the swapchain blit, the next frame);
    /// returns the checks the passes declared. Images stay in the layout of
    /// their last use.
    pub fn finish(mut self, cmd: vk::CommandBuffer) {
        let (stages, accesses) = self.tracker.writes();
        if !stages.is_empty() {
            crate::gpu::memory_barrier(
                &self.device,
                cmd,
                stages,
                accesses,
                vk::PipelineStageFlags2::ALL_COMMANDS | vk::PipelineStageFlags2::HOST,
                vk::AccessFlags2::MEMORY_READ | vk::AccessFlags2::HOST_READ,
            );
            self.barriers += 1;
        }
        if let Some(t) = self.timer.as_deref_mut() {
            t.end(cmd);
            t.set_aliases(None);
        }
    }

    /// Barriers recorded so far (tests).
    pub fn barrier_count(&self) -> u32 {
        self.barriers
    }

    fn collect_checks(&mut self, io: PassIo) {
        match self.second_side {
            None => {
                self.checked_buffers.extend(io.checked_buffers);
                self.checked_images.extend(io.checked_images);
                if io.counts.is_some() {
                    self.counts = io.counts;
                }
            }
            Some(_) => self
                .checked_images
                .extend(io.checked_images.into_iter().map(|mut c| {
                    c.name = format!("compare: {}", c.name);
                    c
                })),
        }
    }

    /// One barrier for every hazard of `uses` against the earlier passes.
    fn cmd_barriers(&mut self, cmd: vk::CommandBuffer, uses: &[Use]) {
        let Some(barrier) = self.tracker.plan(uses) else {
            return;
        };
        let memory = barrier.memory.map(|m| {
            vk::MemoryBarrier2::default()
                .src_stage_mask(m.src_stage)
                .src_access_mask(m.src_access)
                .dst_stage_mask(m.dst_stage)
                .dst_access_mask(m.dst_access)
        });
        crate::gpu::pipeline_barrier(&self.device, cmd, memory, &barrier.images);
        self.barriers += 1;
    }
}

/// A source and destination scope.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Dependency {
    pub src_stage: vk::PipelineStageFlags2,
    pub src_access: vk::AccessFlags2,
    pub dst_stage: vk::PipelineStageFlags2,
    pub dst_access: vk::AccessFlags2,
}

/// What one pass needs before it: at most one global memory barrier and
/// the image transitions.
#[derive(Debug, Default)]
pub struct Barrier {
    pub memory: Option<Dependency>,
    pub images: Vec<Transition>,
}

/// The hazard state of every resource the frame's passes declared.
#[derive(Default)]
pub struct Tracker {
    states: HashMap<Key, State>,
}

impl Tracker {
    /// The barrier `uses` needs against the earlier passes' uses (read
    /// after write, write after write, write after read, layout changes),
    /// None when nothing is needed; then records `uses` as done.
    pub fn plan(&mut self, uses: &[Use]) -> Option<Barrier> {
        let mut src = (vk::PipelineStageFlags2::empty(), vk::AccessFlags2::empty());
        let mut dst = (vk::PipelineStageFlags2::empty(), vk::AccessFlags2::empty());
        let mut images = Vec::new();
        for u in uses {
            let state = self.states.get(&u.key).copied().unwrap_or_default();
            let (stage, access) = (u.access.stage(), u.access.flags());
            let mut hazard = (vk::PipelineStageFlags2::empty(), vk::AccessFlags2::empty());
            if let Some((ws, wa)) = state.write {
                let seen = state.visible.0.contains(stage) && state.visible.1.contains(access);
                if u.access.writes() || !seen {
                    hazard = (hazard.0 | ws, hazard.1 | wa);
                }
            }
            if u.access.writes() {
                hazard.0 |= state.reads;
            }
            if let Some(im) = &u.image {
                let old = match (state.layout, im.contents) {
                    (Some(l), _) => l,
                    (None, Contents::Discard) => vk::ImageLayout::UNDEFINED,
                    (None, Contents::Keep) => im.layout,
                };
                if old != im.layout {
                    // A transition is a write: it waits for every earlier use.
                    // With none this frame (a discarded image), it waits at its
                    // own stage: that chains it to a semaphore wait there (a
                    // swapchain image) and to the frame's first barrier.
                    let written = state
                        .write
                        .map_or(vk::PipelineStageFlags2::empty(), |w| w.0);
                    let earlier = hazard.0 | state.reads | written;
                    let earlier = if earlier.is_empty() { stage } else { earlier };
                    images.push(Transition {
                        image: im.image,
                        range: im.range,
                        old,
                        new: im.layout,
                        src_stage: earlier,
                        src_access: hazard.1,
                        dst_stage: stage,
                        dst_access: access,
                    });
                    hazard = Default::default();
                }
            }
            if !hazard.0.is_empty() {
                src = (src.0 | hazard.0, src.1 | hazard.1);
                dst = (dst.0 | stage, dst.1 | access);
            }
        }
        let memory = (!src.0.is_empty()).then_some(Dependency {
            src_stage: src.0,
            src_access: src.1,
            dst_stage: dst.0,
            dst_access: dst.1,
        });
        // A global memory barrier makes every write of its source stages
        // visible to its destination, whichever resource.
        if let Some(m) = memory {
            for s in self.states.values_mut() {
                if let Some((ws, wa)) = s.write {
                    if m.src_stage.contains(ws) && m.src_access.contains(wa) {
                        s.visible = (s.visible.0 | m.dst_stage, s.visible.1 | m.dst_access);
                    }
                }
            }
        }
        // A transition makes the image's last write visible to its use.
        for t in &images {
            if let Some(s) = self.states.get_mut(&Key::Image(t.image)) {
                s.visible = (s.visible.0 | t.dst_stage, s.visible.1 | t.dst_access);
            }
        }
        self.record(uses);
        (memory.is_some() || !images.is_empty()).then_some(Barrier { memory, images })
    }

    /// The stages and accesses of every write so far.
    pub fn writes(&self) -> (vk::PipelineStageFlags2, vk::AccessFlags2) {
        self.states
            .values()
            .filter_map(|s| s.write)
            .fold(Default::default(), |(s, a), (ws, wa)| (s | ws, a | wa))
    }

    fn record(&mut self, uses: &[Use]) {
        // Writes of this pass replace the resource's last write (a resource
        // written at several stages, e.g. filled then computed, keeps all);
        // a resource the pass also writes has no reads left but its own.
        let written: std::collections::HashSet<Key> = uses
            .iter()
            .filter(|u| u.access.writes())
            .map(|u| u.key)
            .collect();
        for key in &written {
            let s = self.states.entry(*key).or_default();
            s.write = None;
            s.visible = Default::default();
            s.reads = vk::PipelineStageFlags2::empty();
        }
        for u in uses {
            let s = self.states.entry(u.key).or_default();
            if let Some(im) = &u.image {
                s.layout = Some(im.layout);
            }
            if u.access.writes() {
                let (ws, wa) = s.write.unwrap_or_default();
                s.write = Some((ws | u.access.stage(), wa | u.access.write_flags()));
            } else if !written.contains(&u.key) {
                s.reads |= u.access.stage();
            }
        }
    }
}

/// The outputs the passes of a frame declared for the NaN/Inf check.
#[derive(Default)]
pub struct DeclaredChecks {
    pub buffers: Vec<CheckedBuffer>,
    pub images: Vec<CheckedImage>,
    /// The point-set counts buffer (handle, size), if a pass declared one.
    pub counts: Option<(vk::Buffer, u64)>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use ash::vk::Handle;

    /// A use of the buffer with handle `n`.
    fn buffer(n: u64, access: Access) -> Use {
        Use::buffer(vk::Buffer::from_raw(n), access)
    }

    /// A use of the image with handle `n`.
    fn image(n: u64, access: Access, layout: vk::ImageLayout, contents: Contents) -> Use {
        Use::image(vk::Image::from_raw(n), access, layout, contents)
    }

    /// The global memory barrier that `u` needs (there must be one).
    fn memory_before(t: &mut Tracker, u: Use) -> Dependency {
        let b = t.plan(&[u]).expect("a barrier");
        b.memory.expect("a global memory barrier")
    }

    #[test]
    fn read_after_write_waits_for_the_write_once() {
        let mut t = Tracker::default();
        assert!(t.plan(&[buffer(1, Access::ComputeWrite)]).is_none());
        // A read after a write needs a barrier.
        let m = memory_before(&mut t, buffer(1, Access::ComputeRead));
        assert_eq!(m.src_stage, vk::PipelineStageFlags2::COMPUTE_SHADER);
        assert_eq!(m.src_access, vk::AccessFlags2::SHADER_STORAGE_WRITE);
        assert_eq!(m.dst_access, vk::AccessFlags2::SHADER_STORAGE_READ);
        // Already visible to compute reads: a second reader needs nothing.
        assert!(t.plan(&[buffer(1, Access::ComputeRead)]).is_none());
        // A reader at another stage does.
        let m = memory_before(&mut t, buffer(1, Access::TransferRead));
        assert_eq!(m.dst_stage, vk::PipelineStageFlags2::TRANSFER);
    }

    #[test]
    fn reads_need_no_barrier_between_them() {
        let mut t = Tracker::default();
        for access in [Access::ComputeRead, Access::Indirect, Access::TransferRead] {
            assert!(t.plan(&[buffer(1, access)]).is_none());
        }
    }

    #[test]
    fn a_write_waits_for_earlier_reads_and_writes() {
        let mut t = Tracker::default();
        t.plan(&[buffer(1, Access::Indirect)]);
        let m = memory_before(&mut t, buffer(1, Access::TransferWrite));
        assert_eq!(m.src_stage, vk::PipelineStageFlags2::DRAW_INDIRECT);
        assert!(m.src_access.is_empty(), "an execution dependency only");
        let m = memory_before(&mut t, buffer(1, Access::ComputeWrite));
        assert_eq!(m.src_access, vk::AccessFlags2::TRANSFER_WRITE);
    }

    #[test]
    fn one_global_barrier_covers_every_resource_written_before_it() {
        let mut t = Tracker::default();
        t.plan(&[
            buffer(1, Access::ComputeWrite),
            buffer(2, Access::ComputeWrite),
        ]);
        assert!(t.plan(&[buffer(1, Access::ComputeRead)]).is_some());
        // The barrier before the read of 1 made 2 visible too.
        assert!(t.plan(&[buffer(2, Access::ComputeRead)]).is_none());
    }

    #[test]
    fn a_pass_that_reads_and_writes_a_buffer_does_not_wait_for_itself() {
        let mut t = Tracker::default();
        let uses = [
            buffer(1, Access::TransferWrite),
            buffer(1, Access::ComputeWrite),
            buffer(1, Access::Indirect),
        ];
        assert!(t.plan(&uses).is_none());
        // Its writes at both stages are what the next reader waits for.
        let m = memory_before(&mut t, buffer(1, Access::ComputeRead));
        assert_eq!(
            m.src_stage,
            vk::PipelineStageFlags2::TRANSFER | vk::PipelineStageFlags2::COMPUTE_SHADER
        );
    }

    #[test]
    fn image_layouts_follow_the_declarations() {
        let general = vk::ImageLayout::GENERAL;
        let attachment = vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL;
        let mut t = Tracker::default();
        // A discarded image starts from UNDEFINED ...
        let b = t
            .plan(&[image(
                1,
                Access::ColorAttachment,
                attachment,
                Contents::Discard,
            )])
            .unwrap();
        assert_eq!(
            (b.images[0].old, b.images[0].new),
            (vk::ImageLayout::UNDEFINED, attachment)
        );
        // With nothing earlier it waits at its own stage (chaining to a
        // semaphore wait there).
        assert_eq!(
            b.images[0].src_stage,
            vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT
        );
        assert!(b.memory.is_none());
        // ... a kept one is assumed to rest in its layout.
        assert!(t
            .plan(&[image(2, Access::ComputeRead, general, Contents::Keep)])
            .is_none());
        // A change of layout carries the dependency on the write.
        let b = t
            .plan(&[image(1, Access::ComputeRead, general, Contents::Keep)])
            .unwrap();
        let tr = b.images[0];
        assert_eq!((tr.old, tr.new), (attachment, general));
        assert_eq!(
            tr.src_stage,
            vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT
        );
        assert_eq!(tr.src_access, vk::AccessFlags2::COLOR_ATTACHMENT_WRITE);
        assert_eq!(tr.dst_access, vk::AccessFlags2::SHADER_STORAGE_READ);
        assert!(b.memory.is_none(), "the transition carries it");
        // The same layout again: a plain read, no transition.
        assert!(t
            .plan(&[image(1, Access::ComputeRead, general, Contents::Keep)])
            .is_none());
    }

    #[test]
    fn the_writes_so_far_cover_every_written_stage() {
        let mut t = Tracker::default();
        t.plan(&[buffer(1, Access::TransferWrite)]);
        t.plan(&[image(
            1,
            Access::ComputeWrite,
            vk::ImageLayout::GENERAL,
            Contents::Discard,
        )]);
        let (stages, accesses) = t.writes();
        assert_eq!(
            stages,
            vk::PipelineStageFlags2::TRANSFER | vk::PipelineStageFlags2::COMPUTE_SHADER
        );
        assert_eq!(
            accesses,
            vk::AccessFlags2::TRANSFER_WRITE | vk::AccessFlags2::SHADER_STORAGE_WRITE
        );
    }
}
