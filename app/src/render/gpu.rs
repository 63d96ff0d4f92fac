//! The wgpu forward renderer: instanced unit meshes, lines and a ground grid into an off-screen
//! `Rgba8Unorm` texture holding sRGB-encoded bytes, with PNG read-back.

use std::path::Path;

use bytemuck::{Pod, Zeroable};
use glam::{Mat3, Mat4, Vec3};
use wgpu::util::DeviceExt;

use super::RenderError;
use super::mesh::{self, Mesh, MeshVertex};
use super::scene::{RenderScene, Shape};

/// Colour format of the render target: what egui-wgpu accepts as a native texture. Its bytes
/// are sRGB-encoded: the pipelines draw through an [`RENDER_FORMAT`] view of the same texture,
/// so the encoding is done by the rasterizer instead of in every fragment shader.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// The view format the pipelines render through (linear shading, sRGB storage).
pub const RENDER_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Tessellation of the unit meshes at two levels of detail: (sphere segments, sphere rings,
/// cylinder segments, capsule segments, capsule rings per cap). Shapes farther than
/// [`LOD_DISTANCE_M`] from the eye use the coarse level; on a software rasterizer this halves the
/// frame time of 64 humanoids (README "Design decisions").
const TESSELLATION: [(u32, u32, u32, u32, u32); LODS] = [(16, 8, 16, 12, 3), (10, 5, 10, 8, 2)];
const LODS: usize = 2;
/// Eye distance beyond which shapes use the coarse mesh.
pub const LOD_DISTANCE_M: f32 = 8.0;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Globals {
    clip_from_world: [[f32; 4]; 4],
    light_dir_world: [f32; 4],
    eye_world: [f32; 4],
    grid: [f32; 4],
    grid_color: [f32; 4],
    grid_line_color: [f32; 4],
}

/// Per-instance data: world_from_mesh (4 columns), normal matrix (3 padded columns), colour.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Instance {
    world_from_mesh: [[f32; 4]; 4],
    normal_from_mesh: [[f32; 4]; 3],
    color: [f32; 4],
    params: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct LineVertex {
    position: [f32; 3],
    color: [f32; 4],
}

/// Which unit mesh an instance uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MeshKind {
    Cube = 0,
    Sphere = 1,
    Cylinder = 2,
    Capsule = 3,
}

const MESH_KINDS: usize = 4;
const MESH_SLOTS: usize = MESH_KINDS * LODS;

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
}

struct Target {
    width_px: u32,
    height_px: u32,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    render_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
}

/// Counts of what the last [`Renderer::render`] drew.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DrawStats {
    /// Mesh instances (one per shape).
    pub instances: u32,
    /// Line segments.
    pub lines: u32,
    /// Draw calls issued.
    pub draw_calls: u32,
}

/// The renderer. Owns its pipelines and an off-screen target that is resized on demand; works on
/// its own headless device ([`Renderer::headless`]) or on a device shared with egui
/// ([`Renderer::from_device`]).
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter_summary: String,
    srgb_view: bool,
    globals: wgpu::Buffer,
    globals_bind_group: wgpu::BindGroup,
    mesh_pipeline: wgpu::RenderPipeline,
    capsule_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    ground_pipeline: wgpu::RenderPipeline,
    /// Index `kind + MESH_KINDS * lod`.
    meshes: Vec<GpuMesh>,
    instance_buffer: wgpu::Buffer,
    instance_capacity: usize,
    line_buffer: wgpu::Buffer,
    line_capacity: usize,
    target: Option<Target>,
    target_generation: u64,
    // Reused CPU staging to keep steady-state frames allocation-free.
    instances_by_kind: [Vec<Instance>; MESH_SLOTS],
    line_vertices: Vec<LineVertex>,
    last_stats: DrawStats,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("adapter", &self.adapter_summary)
            .finish_non_exhaustive()
    }
}

impl Renderer {
    /// A renderer on its own device, with no window or display. Picks the adapter wgpu prefers
    /// (`WGPU_BACKEND=vulkan|gl` and `WGPU_ADAPTER_NAME` narrow it); on a machine without a GPU
    /// that is lavapipe (software Vulkan).
    pub fn headless() -> Result<Self, RenderError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env().unwrap_or_default(),
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("mpcrl headless renderer"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::NoDevice(e.to_string()))?;
        Ok(Self::from_device(device, queue, &adapter))
    }

    /// A renderer on an existing device (eframe's, so the target can be shown as an egui image).
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, adapter: &wgpu::Adapter) -> Self {
        let info = adapter.get_info();
        let summary = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        // GL (llvmpipe) cannot reinterpret Rgba8Unorm as sRGB; the shaders encode there instead.
        let srgb_view = adapter
            .get_downlevel_capabilities()
            .flags
            .contains(wgpu::DownlevelFlags::VIEW_FORMATS);
        Self::build(device, queue, summary, srgb_view)
    }

    /// Adapter name, backend and type, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu)`.
    pub fn adapter_summary(&self) -> &str {
        &self.adapter_summary
    }

    /// The device the renderer draws with.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// What the last frame drew.
    pub fn last_stats(&self) -> DrawStats {
        self.last_stats
    }

    fn build(
        device: wgpu::Device,
        queue: wgpu::Queue,
        adapter_summary: String,
        srgb_view: bool,
    ) -> Self {
        let target_format = if srgb_view {
            RENDER_FORMAT
        } else {
            COLOR_FORMAT
        };
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mpcrl scene shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let globals_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &bgl,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene layout"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let depth = |write: bool| wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(write),
            depth_compare: Some(wgpu::CompareFunction::LessEqual),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        };
        let color_targets = [Some(wgpu::ColorTargetState {
            format: target_format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let mesh_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let instance_attributes = wgpu::vertex_attr_array![
            2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
            6 => Float32x4, 7 => Float32x4, 8 => Float32x4, 9 => Float32x4, 10 => Float32x4
        ];
        let mesh_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<MeshVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &mesh_attributes,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Instance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &instance_attributes,
            }),
        ];
        let mesh_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("mesh pipeline"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_mesh"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &mesh_buffers,
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: Some(wgpu::Face::Back),
                ..wgpu::PrimitiveState::default()
            },
            depth_stencil: Some(depth(true)),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_mesh"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &color_targets,
            }),
            multiview_mask: None,
            cache: None,
        });
        let capsule_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("capsule pipeline"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_capsule"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &mesh_buffers,
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: Some(wgpu::Face::Back),
                ..wgpu::PrimitiveState::default()
            },
            depth_stencil: Some(depth(true)),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_mesh"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &color_targets,
            }),
            multiview_mask: None,
            cache: None,
        });
        let line_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4];
        let line_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<LineVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &line_attributes,
        })];
        let line_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("line pipeline"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_line"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &line_buffers,
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::LineList,
                ..wgpu::PrimitiveState::default()
            },
            // Overlays are drawn on top ("x-ray"): a CoM plan runs inside the body it plans for.
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(false),
                depth_compare: Some(wgpu::CompareFunction::Always),
                stencil: wgpu::StencilState::default(),
                bias: wgpu::DepthBiasState::default(),
            }),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_line"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &color_targets,
            }),
            multiview_mask: None,
            cache: None,
        });
        let ground_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("ground pipeline"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_ground"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(depth(true)),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_ground"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &color_targets,
            }),
            multiview_mask: None,
            cache: None,
        });
        let upload = |m: Mesh, name: &str| GpuMesh {
            vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(name),
                contents: bytemuck::cast_slice(&m.vertices),
                usage: wgpu::BufferUsages::VERTEX,
            }),
            indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(name),
                contents: bytemuck::cast_slice(&m.indices),
                usage: wgpu::BufferUsages::INDEX,
            }),
            index_count: m.indices.len() as u32,
        };
        let mut meshes = Vec::with_capacity(MESH_SLOTS);
        for (sphere_segments, sphere_rings, cylinder_segments, capsule_segments, capsule_rings) in
            TESSELLATION
        {
            meshes.push(upload(mesh::unit_cube(), "cube"));
            meshes.push(upload(
                mesh::unit_sphere(sphere_segments, sphere_rings),
                "sphere",
            ));
            meshes.push(upload(mesh::unit_cylinder(cylinder_segments), "cylinder"));
            meshes.push(upload(
                mesh::unit_capsule(capsule_segments, capsule_rings),
                "capsule",
            ));
        }
        let instance_capacity = 1024;
        let line_capacity = 1024;
        let instance_buffer = Self::instance_buffer(&device, instance_capacity);
        let line_buffer = Self::line_buffer(&device, line_capacity);
        Self {
            device,
            queue,
            adapter_summary,
            srgb_view,
            globals,
            globals_bind_group,
            mesh_pipeline,
            capsule_pipeline,
            line_pipeline,
            ground_pipeline,
            meshes,
            instance_buffer,
            instance_capacity,
            line_buffer,
            line_capacity,
            target: None,
            target_generation: 0,
            instances_by_kind: Default::default(),
            line_vertices: Vec::new(),
            last_stats: DrawStats::default(),
        }
    }

    fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: (capacity * std::mem::size_of::<Instance>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    fn line_buffer(device: &wgpu::Device, capacity_segments: usize) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("lines"),
            size: (capacity_segments * 2 * std::mem::size_of::<LineVertex>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    fn ensure_target(&mut self, width_px: u32, height_px: u32) -> Result<(), RenderError> {
        let max = self.device.limits().max_texture_dimension_2d;
        if width_px == 0 || height_px == 0 || width_px > max || height_px > max {
            return Err(RenderError::BadSize {
                width_px,
                height_px,
                max_px: max,
            });
        }
        if let Some(t) = &self.target {
            if t.width_px == width_px && t.height_px == height_px {
                return Ok(());
            }
        }
        let size = wgpu::Extent3d {
            width: width_px,
            height: height_px,
            depth_or_array_layers: 1,
        };
        let color = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("scene colour"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: COLOR_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: if self.srgb_view {
                &[RENDER_FORMAT]
            } else {
                &[]
            },
        });
        let depth = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("scene depth"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let color_view = color.create_view(&wgpu::TextureViewDescriptor::default());
        let render_view = if self.srgb_view {
            color.create_view(&wgpu::TextureViewDescriptor {
                format: Some(RENDER_FORMAT),
                ..wgpu::TextureViewDescriptor::default()
            })
        } else {
            color.create_view(&wgpu::TextureViewDescriptor::default())
        };
        let depth_view = depth.create_view(&wgpu::TextureViewDescriptor::default());
        self.target = Some(Target {
            width_px,
            height_px,
            color,
            color_view,
            render_view,
            depth_view,
        });
        self.target_generation += 1;
        Ok(())
    }

    /// Increments whenever the target texture is re-created (a texture registered with egui must
    /// then be re-registered).
    pub fn target_generation(&self) -> u64 {
        self.target_generation
    }

    /// The colour view of the current target (after a [`Renderer::render`]).
    pub fn target_view(&self) -> Option<&wgpu::TextureView> {
        self.target.as_ref().map(|t| &t.color_view)
    }

    fn fill_instances(&mut self, scene: &RenderScene) {
        for list in &mut self.instances_by_kind {
            list.clear();
        }
        let eye = scene.camera.eye_m();
        for inst in &scene.shapes {
            let base = inst.world_from_shape.to_mat4();
            let color = inst.color.0;
            let lod =
                usize::from(inst.world_from_shape.translation_m.distance(eye) > LOD_DISTANCE_M);
            let mut push = |kind: MeshKind, local: Mat4, params: [f32; 4]| {
                let m = base * local;
                let normal = Mat3::from_mat4(m).inverse().transpose();
                let n = normal.to_cols_array_2d();
                if let Some(list) = self
                    .instances_by_kind
                    .get_mut(kind as usize + MESH_KINDS * lod)
                {
                    list.push(Instance {
                        world_from_mesh: m.to_cols_array_2d(),
                        normal_from_mesh: n.map(|c| [c[0], c[1], c[2], 0.0]),
                        color,
                        params,
                    });
                }
            };
            let positive = |v: f32| {
                if v.is_finite() {
                    v.abs().max(1e-5)
                } else {
                    1e-5
                }
            };
            match inst.shape {
                Shape::Box { half_extents_m } => push(
                    MeshKind::Cube,
                    Mat4::from_scale(Vec3::new(
                        positive(half_extents_m.x),
                        positive(half_extents_m.y),
                        positive(half_extents_m.z),
                    )),
                    [0.0; 4],
                ),
                Shape::Sphere { radius_m } => push(
                    MeshKind::Sphere,
                    Mat4::from_scale(Vec3::splat(positive(radius_m))),
                    [0.0; 4],
                ),
                Shape::Cylinder {
                    radius_m,
                    half_height_m,
                } => {
                    let r = positive(radius_m);
                    push(
                        MeshKind::Cylinder,
                        Mat4::from_scale(Vec3::new(r, r, positive(half_height_m))),
                        [0.0; 4],
                    );
                }
                Shape::Capsule {
                    radius_m,
                    half_height_m,
                } => {
                    // One stretched mesh (see `mesh::unit_capsule`); the pose stays rigid.
                    push(
                        MeshKind::Capsule,
                        Mat4::IDENTITY,
                        [positive(radius_m), positive(half_height_m), 0.0, 0.0],
                    );
                }
            }
        }
        self.line_vertices.clear();
        for l in &scene.lines {
            self.line_vertices.push(LineVertex {
                position: l.start_m.to_array(),
                color: l.color.0,
            });
            self.line_vertices.push(LineVertex {
                position: l.end_m.to_array(),
                color: l.color.0,
            });
        }
    }

    /// Draw `scene` into the off-screen target of the given size and submit the work.
    pub fn render(
        &mut self,
        scene: &RenderScene,
        width_px: u32,
        height_px: u32,
    ) -> Result<(), RenderError> {
        self.ensure_target(width_px, height_px)?;
        self.fill_instances(scene);

        let total_instances: usize = self.instances_by_kind.iter().map(Vec::len).sum();
        if total_instances > self.instance_capacity {
            self.instance_capacity = total_instances.next_power_of_two();
            self.instance_buffer = Self::instance_buffer(&self.device, self.instance_capacity);
        }
        let segments = self.line_vertices.len() / 2;
        if segments > self.line_capacity {
            self.line_capacity = segments.next_power_of_two();
            self.line_buffer = Self::line_buffer(&self.device, self.line_capacity);
        }
        let mut ranges = [(0u32, 0u32); MESH_SLOTS];
        let mut offset = 0usize;
        for (range, list) in ranges.iter_mut().zip(self.instances_by_kind.iter()) {
            if !list.is_empty() {
                self.queue.write_buffer(
                    &self.instance_buffer,
                    (offset * std::mem::size_of::<Instance>()) as u64,
                    bytemuck::cast_slice(list),
                );
            }
            *range = (offset as u32, (offset + list.len()) as u32);
            offset += list.len();
        }
        if !self.line_vertices.is_empty() {
            self.queue.write_buffer(
                &self.line_buffer,
                0,
                bytemuck::cast_slice(&self.line_vertices),
            );
        }

        let aspect = width_px as f32 / height_px as f32;
        let ground = scene.ground.unwrap_or_default();
        let globals = Globals {
            clip_from_world: scene.camera.clip_from_world(aspect).to_cols_array_2d(),
            light_dir_world: scene
                .light_dir_world
                .normalize_or(Vec3::Z)
                .extend(0.0)
                .to_array(),
            eye_world: scene.camera.eye_m().extend(1.0).to_array(),
            grid: [
                ground.cell_m.max(1e-3),
                ground.half_size_m.max(1e-3),
                ground.height_m,
                if self.srgb_view { 0.0 } else { 1.0 },
            ],
            grid_color: ground.color.0,
            grid_line_color: ground.line_color.0,
        };
        self.queue
            .write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));

        let Some(target) = &self.target else {
            return Err(RenderError::NoTarget);
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("scene"),
            });
        let mut stats = DrawStats {
            instances: total_instances as u32,
            lines: segments as u32,
            draw_calls: 0,
        };
        {
            // Linear clear colour for the sRGB view; pre-encoded without one.
            let [r, g, b, a] = if self.srgb_view {
                scene.background.0
            } else {
                let [sr, sg, sb] = scene.background.to_srgb8();
                [
                    f32::from(sr) / 255.0,
                    f32::from(sg) / 255.0,
                    f32::from(sb) / 255.0,
                    scene.background.0[3],
                ]
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene pass"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target.render_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: f64::from(r),
                            g: f64::from(g),
                            b: f64::from(b),
                            a: f64::from(a),
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &target.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.globals_bind_group, &[]);
            if scene.ground.is_some() {
                pass.set_pipeline(&self.ground_pipeline);
                pass.draw(0..6, 0..1);
                stats.draw_calls += 1;
            }
            pass.set_vertex_buffer(1, self.instance_buffer.slice(..));
            for (kind, (mesh, (start, end))) in self.meshes.iter().zip(ranges).enumerate() {
                if end > start {
                    if kind % MESH_KINDS == MeshKind::Capsule as usize {
                        pass.set_pipeline(&self.capsule_pipeline);
                    } else {
                        pass.set_pipeline(&self.mesh_pipeline);
                    }
                    pass.set_vertex_buffer(0, mesh.vertices.slice(..));
                    pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..mesh.index_count, 0, start..end);
                    stats.draw_calls += 1;
                }
            }
            if segments > 0 {
                pass.set_pipeline(&self.line_pipeline);
                pass.set_vertex_buffer(0, self.line_buffer.slice(..));
                pass.draw(0..(segments as u32 * 2), 0..1);
                stats.draw_calls += 1;
            }
        }
        self.queue.submit([encoder.finish()]);
        self.last_stats = stats;
        Ok(())
    }

    /// Copy the current target back to the CPU as an 8-bit sRGB RGBA image.
    pub fn read_back(&mut self) -> Result<image::RgbaImage, RenderError> {
        let Some(target) = &self.target else {
            return Err(RenderError::NoTarget);
        };
        let (w, h) = (target.width_px, target.height_px);
        let unpadded = w * 4;
        let padded = unpadded.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: u64::from(padded) * u64::from(h),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("read-back"),
            });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &target.color,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([encoder.finish()]);
        let slice = buffer.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::ReadBack(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::ReadBack(e.to_string()))?
            .map_err(|e| RenderError::ReadBack(e.to_string()))?;
        let mut pixels = Vec::with_capacity((unpadded * h) as usize);
        {
            let view = slice
                .get_mapped_range()
                .map_err(|e| RenderError::ReadBack(e.to_string()))?;
            for row in view.chunks(padded as usize).take(h as usize) {
                pixels.extend_from_slice(row.get(..unpadded as usize).unwrap_or(row));
            }
        }
        buffer.unmap();
        image::RgbaImage::from_raw(w, h, pixels)
            .ok_or(RenderError::ReadBack("short pixel buffer".into()))
    }

    /// Render `scene` at `width_px × height_px` and read it back.
    pub fn render_to_image(
        &mut self,
        scene: &RenderScene,
        width_px: u32,
        height_px: u32,
    ) -> Result<image::RgbaImage, RenderError> {
        self.render(scene, width_px, height_px)?;
        self.read_back()
    }

    /// Block until the GPU has finished the submitted work (for timing).
    pub fn wait_idle(&self) -> Result<(), RenderError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| RenderError::ReadBack(e.to_string()))
    }
}

/// Write an image as PNG, naming the file in the error.
pub fn write_png(image: &image::RgbaImage, path: &Path) -> Result<(), RenderError> {
    image
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| RenderError::WritePng {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
}
