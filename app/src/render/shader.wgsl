// Forward renderer of instanced unit meshes, unlit lines and a procedural ground grid.
// Colours arrive in linear RGB and are written through an Rgba8UnormSrgb view, so the
// rasterizer encodes them; the texture itself is Rgba8Unorm for egui-wgpu. Where views cannot
// reinterpret formats (GL), grid.w = 1 and the fragment stages encode instead.

struct Globals {
    clip_from_world: mat4x4<f32>,
    light_dir_world: vec4<f32>,
    eye_world: vec4<f32>,
    // x: cell size (m), y: half size (m), z: height (m), w: 1 = encode sRGB in the shader.
    grid: vec4<f32>,
    grid_color: vec4<f32>,
    grid_line_color: vec4<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;

fn encode(c: vec3<f32>) -> vec3<f32> {
    if (globals.grid.w < 0.5) {
        return c;
    }
    let x = clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
    let lo = x * 12.92;
    let hi = 1.055 * pow(x, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(hi, lo, x <= vec3<f32>(0.0031308));
}

struct MeshIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) n0: vec4<f32>,
    @location(7) n1: vec4<f32>,
    @location(8) n2: vec4<f32>,
    @location(9) color: vec4<f32>,
    // Capsules: x = radius (m), y = half height (m).
    @location(10) params: vec4<f32>,
};

struct MeshOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_world: vec3<f32>,
    @location(1) color: vec4<f32>,
};

@vertex
fn vs_mesh(v: MeshIn) -> MeshOut {
    let world_from_mesh = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let normal_from_mesh = mat3x3<f32>(v.n0.xyz, v.n1.xyz, v.n2.xyz);
    var out: MeshOut;
    out.clip = globals.clip_from_world * world_from_mesh * vec4<f32>(v.position, 1.0);
    out.normal_world = normal_from_mesh * v.normal;
    out.color = v.color;
    return out;
}

// Capsules from `unit_capsule`: the normal is the unit-sphere direction and the sign of z picks
// the cap, so radius and half height stretch it without distorting the normals.
@vertex
fn vs_capsule(v: MeshIn) -> MeshOut {
    let world_from_shape = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let rotation = mat3x3<f32>(v.n0.xyz, v.n1.xyz, v.n2.xyz);
    let local = v.normal * v.params.x + vec3<f32>(0.0, 0.0, sign(v.position.z) * v.params.y);
    var out: MeshOut;
    out.clip = globals.clip_from_world * world_from_shape * vec4<f32>(local, 1.0);
    out.normal_world = rotation * v.normal;
    out.color = v.color;
    return out;
}

@fragment
fn fs_mesh(f: MeshOut) -> @location(0) vec4<f32> {
    let n = normalize(f.normal_world);
    let l = normalize(globals.light_dir_world.xyz);
    let diffuse = max(dot(n, l), 0.0);
    // Sky/ground hemisphere ambient so faces away from the light keep their shape.
    let hemi = 0.5 + 0.5 * n.z;
    let shade = 0.22 + 0.18 * hemi + 0.6 * diffuse;
    return vec4<f32>(encode(f.color.rgb * shade), f.color.a);
}

struct LineIn {
    @location(0) position: vec3<f32>,
    @location(1) color: vec4<f32>,
};

struct LineOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_line(v: LineIn) -> LineOut {
    var out: LineOut;
    out.clip = globals.clip_from_world * vec4<f32>(v.position, 1.0);
    out.color = v.color;
    return out;
}

@fragment
fn fs_line(f: LineOut) -> @location(0) vec4<f32> {
    return vec4<f32>(encode(f.color.rgb), f.color.a);
}

struct GroundOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_ground(@builtin(vertex_index) i: u32) -> GroundOut {
    // Two triangles covering the square |x|, |y| <= half size at the grid height.
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let c = corners[i] * globals.grid.y;
    let world = vec3<f32>(c.x, c.y, globals.grid.z);
    var out: GroundOut;
    out.clip = globals.clip_from_world * vec4<f32>(world, 1.0);
    out.world = world;
    return out;
}

@fragment
fn fs_ground(f: GroundOut) -> @location(0) vec4<f32> {
    let cell = globals.grid.x;
    let p = f.world.xy / cell;
    // Anti-aliased grid lines about one pixel wide.
    let w = fwidth(p);
    let g = abs(fract(p - 0.5) - 0.5) / max(w, vec2<f32>(1e-6));
    let line = 1.0 - min(min(g.x, g.y), 1.0);
    // Fade the lines with distance so the horizon does not shimmer.
    let dist = length(f.world - globals.eye_world.xyz);
    let fade = clamp(1.0 - dist / (globals.grid.y * 0.9), 0.0, 1.0);
    let c = mix(globals.grid_color.rgb, globals.grid_line_color.rgb, line * fade);
    return vec4<f32>(encode(c), 1.0);
}
