// Floor: a compute kernel that does nothing, one invocation per pixel. What
// a dispatch costs before any work.
@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
}
