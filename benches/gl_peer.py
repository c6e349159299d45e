"""The Shadertoy-style baseline for `vkmarch bench`: the tutorial's displaced
stage as a GLSL fragment shader, rendered headless through EGL by the same
Mesa driver (llvmpipe here), timed as the median of 6 frames after 2 warm-up
frames. `verbatim` is the tutorial's code (normal and shading inside the
loop); `after-loop` is the same shader as an expert writes it, the loop only
finding the hit and the shading after it. Needs `pip install moderngl`.
Usage: python3 benches/gl_peer.py 1920 1080 [verbatim|after-loop]
"""
import time, statistics, struct, sys
import moderngl

W, H = int(sys.argv[1]), int(sys.argv[2])
VARIANT = sys.argv[3] if len(sys.argv) > 3 else 'verbatim'
if VARIANT not in ('verbatim', 'after-loop'):
    sys.exit(f"unknown variant {VARIANT!r}: verbatim or after-loop")

COMMON = '''
#version 330
in vec2 vUV; out vec4 o_color;
float distance_from_sphere(in vec3 p, in vec3 c, float r){ return length(p - c) - r; }
float map_the_world(in vec3 p){
  float displacement = sin(5.0 * p.x) * sin(5.0 * p.y) * sin(5.0 * p.z) * 0.25;
  float sphere_0 = distance_from_sphere(p, vec3(0.0), 1.0);
  return sphere_0 + displacement; }
vec3 calculate_normal(in vec3 p){
  const vec3 small_step = vec3(0.001, 0.0, 0.0);
  float gx = map_the_world(p + small_step.xyy) - map_the_world(p - small_step.xyy);
  float gy = map_the_world(p + small_step.yxy) - map_the_world(p - small_step.yxy);
  float gz = map_the_world(p + small_step.yyx) - map_the_world(p - small_step.yyx);
  return normalize(vec3(gx, gy, gz)); }
'''
VERBATIM = '''
vec3 ray_march(in vec3 ro, in vec3 rd){
  float total_distance_traveled = 0.0;
  for (int i = 0; i < 32; ++i) {
    vec3 current_position = ro + total_distance_traveled * rd;
    float distance_to_closest = map_the_world(current_position);
    if (distance_to_closest < 0.001) {
      vec3 normal = calculate_normal(current_position);
      vec3 light_position = vec3(2.0, -5.0, 3.0);
      vec3 direction_to_light = normalize(current_position - light_position);
      float diffuse_intensity = max(0.0, dot(normal, direction_to_light));
      return vec3(1.0, 0.0, 0.0) * diffuse_intensity; }
    if (total_distance_traveled > 1000.0) break;
    total_distance_traveled += distance_to_closest; }
  return vec3(0.0); }
'''
AFTER_LOOP = '''
vec3 ray_march(in vec3 ro, in vec3 rd){
  float total_distance_traveled = 0.0;
  bool hit = false;
  for (int i = 0; i < 32; ++i) {
    float distance_to_closest = map_the_world(ro + total_distance_traveled * rd);
    if (distance_to_closest < 0.001) { hit = true; break; }
    if (total_distance_traveled > 1000.0) break;
    total_distance_traveled += distance_to_closest; }
  if (!hit) return vec3(0.0);
  vec3 current_position = ro + total_distance_traveled * rd;
  vec3 normal = calculate_normal(current_position);
  vec3 direction_to_light = normalize(current_position - vec3(2.0, -5.0, 3.0));
  return vec3(1.0, 0.0, 0.0) * max(0.0, dot(normal, direction_to_light)); }
'''
MAIN = '''
void main(){ vec2 uv = vUV.st * 2.0 - 1.0; vec3 ro = vec3(0.0, 0.0, -5.0); vec3 rd = vec3(uv, 1.0);
  o_color = vec4(ray_march(ro, rd), 1.0); }
'''

ctx = moderngl.create_standalone_context(backend='egl')
print(ctx.info['GL_RENDERER'], ctx.info['GL_VERSION'])
prog = ctx.program(vertex_shader='''
#version 330
in vec2 pos; out vec2 vUV;
void main(){ vUV = pos*0.5+0.5; gl_Position = vec4(pos,0,1); }''',
fragment_shader=COMMON + (VERBATIM if VARIANT == 'verbatim' else AFTER_LOOP) + MAIN)
vbo = ctx.buffer(struct.pack('8f', -1,-1, 1,-1, -1,1, 1,1))
vao = ctx.vertex_array(prog, [(vbo, '2f', 'pos')])
fbo = ctx.framebuffer(color_attachments=[ctx.texture((W, H), 4, dtype='f4')])
fbo.use()
times = []
for i in range(8):
    t0 = time.perf_counter(); vao.render(moderngl.TRIANGLE_STRIP); ctx.finish(); t1 = time.perf_counter()
    times.append(t1 - t0)
m = statistics.median(times[2:])
print(f"GL fragment peer ({VARIANT}) {W}x{H}: median {m*1e3:.1f} ms, {W*H/m/1e6:.1f} Mpix/s")
