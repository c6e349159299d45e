//! Barriers from each resource's last use. A submission's commands say how
//! they use each buffer and image; [`Hazards`] remembers the last use of each
//! one within the submission and asks for a barrier only where the next use
//! depends on it (anything after a write, a write after reads, a layout
//! change), with exactly the stages and accesses the two uses involve. So a
//! command list can be reordered, or a command added, without its barriers
//! going stale, and the synchronization validation the tests run with checks
//! the result.
//!
//! An image's contents do not outlive its submission: its first use in a
//! submission starts from `UNDEFINED`, and a first use that only reads is
//! refused, since it would read undefined texels.

use std::collections::HashMap;

use ash::vk;

/// Every access flag that writes memory.
const WRITES: vk::AccessFlags = vk::AccessFlags::from_raw(
    vk::AccessFlags::SHADER_WRITE.as_raw()
        | vk::AccessFlags::TRANSFER_WRITE.as_raw()
        | vk::AccessFlags::HOST_WRITE.as_raw()
        | vk::AccessFlags::MEMORY_WRITE.as_raw(),
);

/// A buffer or image (with its mip levels), by handle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum Resource {
    Buffer(vk::Buffer),
    Image(vk::Image, u32),
}

/// How one command uses one resource.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Use {
    pub stage: vk::PipelineStageFlags,
    pub access: vk::AccessFlags,
    /// The layout an image must be in; `UNDEFINED` for buffers.
    pub layout: vk::ImageLayout,
}

impl Use {
    pub fn buffer(stage: vk::PipelineStageFlags, access: vk::AccessFlags) -> Self {
        Self {
            stage,
            access,
            layout: vk::ImageLayout::UNDEFINED,
        }
    }

    pub fn image(
        stage: vk::PipelineStageFlags,
        access: vk::AccessFlags,
        layout: vk::ImageLayout,
    ) -> Self {
        Self {
            stage,
            access,
            layout,
        }
    }

    fn writes(&self) -> bool {
        self.access.intersects(WRITES)
    }

    /// Two uses of one resource by one command, as one (a buffer bound both
    /// as uniform and as storage buffer).
    fn merged(self, other: Use) -> Use {
        Use {
            stage: self.stage | other.stage,
            access: self.access | other.access,
            layout: self.layout,
        }
    }
}

/// The dependency one resource's next use has on its last.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Barrier {
    pub resource: Resource,
    pub src_stage: vk::PipelineStageFlags,
    pub src_access: vk::AccessFlags,
    pub dst_stage: vk::PipelineStageFlags,
    pub dst_access: vk::AccessFlags,
    pub old_layout: vk::ImageLayout,
    pub new_layout: vk::ImageLayout,
}

/// The barriers one command needs before it, as one `vkCmdPipelineBarrier`.
#[derive(Debug, Default)]
pub(super) struct CommandBarriers {
    pub src_stages: vk::PipelineStageFlags,
    pub dst_stages: vk::PipelineStageFlags,
    pub barriers: Vec<Barrier>,
}

/// Since its last write (or first use), the uses a resource has had.
#[derive(Debug, Clone, Copy)]
struct LastUse {
    /// The stages and accesses to wait for: the write, or the reads since.
    stage: vk::PipelineStageFlags,
    access: vk::AccessFlags,
    layout: vk::ImageLayout,
    written: bool,
    /// The submission's last write, which the host may read after the fence.
    last_write: Option<(vk::PipelineStageFlags, vk::AccessFlags)>,
}

/// The last use of every resource a submission has touched so far.
#[derive(Debug, Default)]
pub(super) struct Hazards {
    last: HashMap<Resource, LastUse>,
}

/// A command whose uses cannot be ordered: it reads an image that nothing
/// in the submission wrote.
#[derive(Debug, PartialEq, Eq)]
pub(super) struct ReadsUndefinedImage;

impl Hazards {
    /// The barriers a command with `uses` needs after everything before it;
    /// records its uses as the resources' last.
    pub fn before(
        &mut self,
        uses: &[(Resource, Use)],
    ) -> Result<CommandBarriers, ReadsUndefinedImage> {
        let mut merged: Vec<(Resource, Use)> = Vec::with_capacity(uses.len());
        for &(resource, use_) in uses {
            match merged.iter_mut().find(|(r, _)| *r == resource) {
                Some((_, seen)) => *seen = seen.merged(use_),
                None => merged.push((resource, use_)),
            }
        }
        let mut out = CommandBarriers::default();
        for (resource, use_) in merged {
            if let Some(barrier) = self.use_resource(resource, use_)? {
                out.src_stages |= barrier.src_stage;
                out.dst_stages |= barrier.dst_stage;
                out.barriers.push(barrier);
            }
        }
        Ok(out)
    }

    fn use_resource(
        &mut self,
        resource: Resource,
        next: Use,
    ) -> Result<Option<Barrier>, ReadsUndefinedImage> {
        let image = matches!(resource, Resource::Image(..));
        let previous = self.last.get(&resource).copied();
        let barrier = match &previous {
            None if image && !next.writes() => return Err(ReadsUndefinedImage),
            // Host writes before the submission are visible to it by the
            // submission's own ordering; an image starts with no contents.
            None if image => Some(Barrier {
                resource,
                src_stage: vk::PipelineStageFlags::TOP_OF_PIPE,
                src_access: vk::AccessFlags::empty(),
                dst_stage: next.stage,
                dst_access: next.access,
                old_layout: vk::ImageLayout::UNDEFINED,
                new_layout: next.layout,
            }),
            None => None,
            Some(last) if last.written || next.writes() || last.layout != next.layout => {
                Some(Barrier {
                    resource,
                    src_stage: last.stage,
                    src_access: last.access & WRITES,
                    dst_stage: next.stage,
                    dst_access: next.access,
                    old_layout: last.layout,
                    new_layout: next.layout,
                })
            }
            // A read after reads waits for nothing; a later write must wait
            // for all of them.
            Some(last) => {
                let last = LastUse {
                    stage: last.stage | next.stage,
                    access: last.access | next.access,
                    ..*last
                };
                self.last.insert(resource, last);
                return Ok(None);
            }
        };
        self.last.insert(
            resource,
            LastUse {
                stage: next.stage,
                access: next.access,
                layout: next.layout,
                written: next.writes(),
                last_write: if next.writes() {
                    Some((next.stage, next.access & WRITES))
                } else {
                    previous.and_then(|last| last.last_write)
                },
            },
        );
        Ok(barrier)
    }

    /// The stages and accesses of the buffer writes the host may read once
    /// the submission's fence has signalled; `None` when nothing wrote one.
    pub fn host_reads_after(&self) -> Option<(vk::PipelineStageFlags, vk::AccessFlags)> {
        self.last
            .iter()
            .filter(|(resource, _)| matches!(resource, Resource::Buffer(_)))
            .filter_map(|(_, last)| last.last_write)
            .reduce(|(stage, access), (s, a)| (stage | s, access | a))
    }
}

#[cfg(test)]
mod tests {
    use ash::vk::Handle as _;

    use super::*;

    type Stage = vk::PipelineStageFlags;
    type Access = vk::AccessFlags;
    type Layout = vk::ImageLayout;

    fn buffer(n: u64) -> Resource {
        Resource::Buffer(vk::Buffer::from_raw(n))
    }

    fn image(n: u64) -> Resource {
        Resource::Image(vk::Image::from_raw(n), 1)
    }

    fn shader_write_image() -> Use {
        Use::image(Stage::COMPUTE_SHADER, Access::SHADER_WRITE, Layout::GENERAL)
    }

    fn storage() -> Use {
        Use::buffer(
            Stage::COMPUTE_SHADER,
            Access::SHADER_READ | Access::SHADER_WRITE,
        )
    }

    fn uniform() -> Use {
        Use::buffer(Stage::COMPUTE_SHADER, Access::UNIFORM_READ)
    }

    fn transfer_read() -> Use {
        Use::buffer(Stage::TRANSFER, Access::TRANSFER_READ)
    }

    #[test]
    fn an_image_starts_undefined_and_its_copy_waits_for_the_dispatch() {
        let mut hazards = Hazards::default();
        let first = hazards.before(&[(image(1), shader_write_image())]).unwrap();
        assert_eq!(first.barriers.len(), 1);
        assert_eq!(first.barriers[0].old_layout, Layout::UNDEFINED);
        assert_eq!(first.barriers[0].new_layout, Layout::GENERAL);
        assert_eq!(first.src_stages, Stage::TOP_OF_PIPE);

        let copy = Use::image(
            Stage::TRANSFER,
            Access::TRANSFER_READ,
            Layout::TRANSFER_SRC_OPTIMAL,
        );
        let second = hazards.before(&[(image(1), copy)]).unwrap();
        assert_eq!(
            second.barriers,
            [Barrier {
                resource: image(1),
                src_stage: Stage::COMPUTE_SHADER,
                src_access: Access::SHADER_WRITE,
                dst_stage: Stage::TRANSFER,
                dst_access: Access::TRANSFER_READ,
                old_layout: Layout::GENERAL,
                new_layout: Layout::TRANSFER_SRC_OPTIMAL,
            }]
        );
    }

    #[test]
    fn reading_an_image_nothing_wrote_is_refused() {
        let copy = Use::image(
            Stage::TRANSFER,
            Access::TRANSFER_READ,
            Layout::TRANSFER_SRC_OPTIMAL,
        );
        assert_eq!(
            Hazards::default().before(&[(image(1), copy)]).unwrap_err(),
            ReadsUndefinedImage
        );
    }

    #[test]
    fn two_dispatches_writing_one_buffer_are_ordered() {
        let mut hazards = Hazards::default();
        assert!(hazards
            .before(&[(buffer(1), storage())])
            .unwrap()
            .barriers
            .is_empty());
        let second = hazards.before(&[(buffer(1), storage())]).unwrap();
        assert_eq!(second.barriers.len(), 1);
        assert_eq!(second.barriers[0].src_access, Access::SHADER_WRITE);
    }

    #[test]
    fn reads_after_reads_need_no_barrier_but_a_later_write_waits_for_them_all() {
        let mut hazards = Hazards::default();
        hazards.before(&[(buffer(1), uniform())]).unwrap();
        assert!(hazards
            .before(&[(buffer(1), transfer_read())])
            .unwrap()
            .barriers
            .is_empty());
        let write = hazards.before(&[(buffer(1), storage())]).unwrap();
        assert_eq!(write.src_stages, Stage::COMPUTE_SHADER | Stage::TRANSFER);
        assert_eq!(write.barriers[0].src_access, Access::empty());
    }

    #[test]
    fn one_command_binding_a_buffer_twice_uses_it_once() {
        let mut hazards = Hazards::default();
        hazards.before(&[(buffer(1), storage())]).unwrap();
        let both = hazards
            .before(&[(buffer(1), uniform()), (buffer(1), storage())])
            .unwrap();
        assert_eq!(both.barriers.len(), 1);
        assert_eq!(
            both.barriers[0].dst_access,
            Access::UNIFORM_READ | Access::SHADER_READ | Access::SHADER_WRITE
        );
    }

    #[test]
    fn the_host_waits_for_a_buffer_write_that_a_copy_read_since() {
        let mut hazards = Hazards::default();
        hazards.before(&[(buffer(1), storage())]).unwrap();
        hazards.before(&[(buffer(1), transfer_read())]).unwrap();
        assert_eq!(
            hazards.host_reads_after(),
            Some((Stage::COMPUTE_SHADER, Access::SHADER_WRITE))
        );
    }

    #[test]
    fn the_host_waits_only_for_buffer_writes() {
        let mut hazards = Hazards::default();
        hazards.before(&[(image(1), shader_write_image())]).unwrap();
        hazards.before(&[(buffer(2), uniform())]).unwrap();
        assert_eq!(hazards.host_reads_after(), None);
        let copy_out = Use::buffer(Stage::TRANSFER, Access::TRANSFER_WRITE);
        hazards.before(&[(buffer(3), copy_out)]).unwrap();
        assert_eq!(
            hazards.host_reads_after(),
            Some((Stage::TRANSFER, Access::TRANSFER_WRITE))
        );
    }
}
