//! [`Engine`]: the device, its queue and limits, the pipeline cache and the scratch buffers
//! that every GPU stage shares; adapter choice and the `cand-gpu info` report.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::num::NonZeroU64;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use super::error::GpuError;
use super::layout::Dispatch;
use super::plan::{KernelConfig, KernelForm};
use super::pool::Scratch;

/// How long one wait for the device may take before it counts as hung.
pub(crate) const WAIT_LIMIT: Duration = Duration::from_secs(120);

/// How to pick an adapter.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct EngineOptions {
    /// Use the first adapter whose name contains this (case-insensitive); `None` picks by
    /// device type: discrete GPU, then integrated, then virtual, then CPU (lavapipe).
    pub adapter: Option<String>,
}

impl EngineOptions {
    /// Options from the environment: `CAND_ADAPTER` names the adapter.
    pub fn from_env() -> Self {
        EngineOptions {
            adapter: std::env::var("CAND_ADAPTER").ok().filter(|s| !s.trim().is_empty()),
        }
    }
}

/// The GPU engine: a device and queue with everything the stages share. Cheap to clone (a
/// handle); evaluators and device fields keep it alive.
///
/// Create one with [`Engine::new`] (picks an adapter) or hand it a device your application
/// owns with [`Engine::from_device`].
#[derive(Clone)]
pub struct Engine {
    pub(crate) inner: Arc<Inner>,
}

pub(crate) struct Inner {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub config: KernelConfig,
    /// Storage buffers may also be mapped for reading (on CPU adapters, where all memory is
    /// host memory): the kernel then writes straight into the buffer that is read back.
    pub mappable: bool,
    lost: Arc<Mutex<Option<String>>>,
    uncaptured: Arc<Mutex<Option<String>>>,
    pub bind_layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    /// The engine's one pipeline cache: every stage's pipelines by [`PipelineKey`].
    pipelines: Mutex<HashMap<PipelineKey, Vec<wgpu::ComputePipeline>>>,
    pub scratch: Mutex<Scratch>,
    /// Grow-only buffers a stage's object left behind for the next one of its kind (by type):
    /// a stage made once per run (a backend's marcher) then reuses the last run's device
    /// buffers instead of allocating and growing them again.
    parked: Mutex<HashMap<std::any::TypeId, Box<dyn std::any::Any + Send>>>,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("adapter", &self.inner.info.name)
            .field("backend", &self.inner.info.backend)
            .finish()
    }
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

/// Preference of a device type: lower is better.
fn type_rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// Preference of a backend: the native compute APIs before OpenGL.
fn backend_rank(b: wgpu::Backend) -> u8 {
    match b {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        wgpu::Backend::Gl => 1,
        _ => 2,
    }
}

/// Picks among adapters described by (info, can compute): by name substring when `wanted` is
/// given, else by device type then backend, first found first. Plain data, so it is tested
/// without a GPU.
pub(crate) fn choose(adapters: &[(wgpu::AdapterInfo, bool)], wanted: Option<&str>) -> Result<usize, GpuError> {
    let usable: Vec<usize> = (0..adapters.len()).filter(|&i| adapters[i].1).collect();
    if let Some(w) = wanted {
        let needle = w.to_lowercase();
        return usable
            .iter()
            .copied()
            .find(|&i| adapters[i].0.name.to_lowercase().contains(&needle))
            .ok_or_else(|| GpuError::AdapterNotFound {
                wanted: w.to_string(),
                available: adapters
                    .iter()
                    .map(|a| format!("{} ({:?})", a.0.name, a.0.backend))
                    .collect(),
            });
    }
    usable
        .iter()
        .copied()
        .min_by_key(|&i| {
            (
                type_rank(adapters[i].0.device_type),
                backend_rank(adapters[i].0.backend),
                i,
            )
        })
        .ok_or(GpuError::NoAdapter)
}

fn enumerate() -> (wgpu::Instance, Vec<wgpu::Adapter>, Vec<(wgpu::AdapterInfo, bool)>) {
    let instance = instance();
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let infos = adapters
        .iter()
        .map(|a| {
            (
                a.get_info(),
                a.get_downlevel_capabilities()
                    .flags
                    .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS),
            )
        })
        .collect();
    (instance, adapters, infos)
}

/// The adapter [`Engine::new`] would open for `options`, found without opening a device:
/// enumerating adapters costs a fraction of a device's start, so a caller can decide
/// whether the GPU is worth starting.
///
/// # Errors
/// As [`Engine::new`]: [`GpuError::NoAdapter`], [`GpuError::AdapterNotFound`].
pub fn probe(options: &EngineOptions) -> Result<wgpu::AdapterInfo, GpuError> {
    let (_instance, _adapters, infos) = enumerate();
    let chosen = choose(&infos, options.adapter.as_deref())?;
    Ok(infos[chosen].0.clone())
}

impl Engine {
    /// Opens a device on the adapter `options` picks, with the adapter's real limits.
    ///
    /// # Errors
    /// [`GpuError::NoAdapter`] (with the fix) when none can compute,
    /// [`GpuError::AdapterNotFound`] when `options.adapter` matches none,
    /// [`GpuError::RequestDevice`] when the adapter refuses.
    pub fn new(options: &EngineOptions) -> Result<Engine, GpuError> {
        let (_instance, adapters, infos) = enumerate();
        let chosen = choose(&infos, options.adapter.as_deref())?;
        let adapter = &adapters[chosen];
        let info = infos[chosen].0.clone();
        // On a CPU adapter all memory is host memory, so storage buffers that can be mapped
        // save a copy of every field; on GPUs they would live in slow memory.
        let mappable = info.device_type == wgpu::DeviceType::Cpu
            && adapter.features().contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS);
        let desc = wgpu::DeviceDescriptor {
            label: Some("cand-gpu device"),
            required_features: if mappable {
                wgpu::Features::MAPPABLE_PRIMARY_BUFFERS
            } else {
                wgpu::Features::empty()
            },
            required_limits: adapter.limits(),
            ..Default::default()
        };
        let (device, queue) =
            pollster::block_on(adapter.request_device(&desc)).map_err(|e| GpuError::RequestDevice {
                adapter: info.name.clone(),
                message: e.to_string(),
            })?;
        let lost = Arc::new(Mutex::new(None));
        let l = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            *lock(&l) = Some(match reason {
                wgpu::DeviceLostReason::Destroyed => format!("the device was destroyed ({message})"),
                _ => format!("{reason:?}: {message}"),
            });
        });
        // Errors outside our error scopes become values we report on the next call, rather
        // than wgpu's default panic.
        let uncaptured = Arc::new(Mutex::new(None));
        let u = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut slot = lock(&u);
            if slot.is_none() {
                *slot = Some(e.to_string());
            }
        }));
        Ok(Engine::build(device, queue, info, mappable, lost, uncaptured, None))
    }

    /// An engine on a device the application owns. The application keeps its own error
    /// handler and device-lost callback; the engine catches its own errors with error scopes.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue) -> Engine {
        let info = device.adapter_info();
        let mappable = info.device_type == wgpu::DeviceType::Cpu
            && device.features().contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS);
        Engine::build(
            device,
            queue,
            info,
            mappable,
            Arc::new(Mutex::new(None)),
            Arc::new(Mutex::new(None)),
            None,
        )
    }

    fn build(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: wgpu::AdapterInfo,
        mappable: bool,
        lost: Arc<Mutex<Option<String>>>,
        uncaptured: Arc<Mutex<Option<String>>>,
        config: Option<KernelConfig>,
    ) -> Engine {
        let limits = device.limits();
        let config = config.unwrap_or_else(|| KernelConfig::new(&limits, &info));
        let uniform = |binding, dynamic, min: Option<u64>| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: dynamic,
                min_binding_size: min.and_then(NonZeroU64::new),
            },
            count: None,
        };
        let storage = |binding, read_only| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cand-gpu eval bind group layout"),
            entries: &[
                uniform(0, true, Some(std::mem::size_of::<Dispatch>() as u64)),
                uniform(1, true, Some(config.window_bytes())),
                uniform(2, false, None),
                storage(3, true),
                storage(4, false),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("cand-gpu eval pipeline layout"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        Engine {
            inner: Arc::new(Inner {
                device,
                queue,
                info,
                limits,
                config,
                mappable,
                lost,
                uncaptured,
                bind_layout,
                pipeline_layout,
                pipelines: Mutex::new(HashMap::new()),
                scratch: Mutex::new(Scratch::default()),
                parked: Mutex::new(HashMap::new()),
            }),
        }
    }

    /// The same device with kernels shaped by `config` instead of the device's own choice, so
    /// that tests can run the GPU kernel shape on a CPU adapter. `config` must respect the
    /// device's limits (alignments that are multiples of the device's, windows and workgroups
    /// no larger than allowed). The new engine has its own pipeline cache and scratch.
    #[doc(hidden)]
    pub fn with_kernel_config(&self, config: KernelConfig) -> Engine {
        let i = &self.inner;
        Engine::build(
            i.device.clone(),
            i.queue.clone(),
            i.info.clone(),
            i.mappable,
            i.lost.clone(),
            i.uncaptured.clone(),
            Some(config),
        )
    }

    /// The same device with the marching-cubes, supercell and culling kernels in `form`
    /// whatever the adapter's type: how tests hold the hardware form against the software
    /// form on lavapipe, and how a user checks one against the other (`CAND_KERNEL_FORM`
    /// does the same for a whole process). The new engine has its own pipeline cache.
    pub fn with_kernel_form(&self, form: KernelForm) -> Engine {
        self.with_kernel_config(KernelConfig {
            form,
            ..self.inner.config.clone()
        })
    }

    /// The kernel configuration in use.
    pub fn kernel_config(&self) -> &KernelConfig {
        &self.inner.config
    }

    /// The device.
    pub fn device(&self) -> &wgpu::Device {
        &self.inner.device
    }

    /// The queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.inner.queue
    }

    /// The adapter the device runs on.
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.inner.info
    }

    /// The device's limits (the adapter's own, not wgpu's defaults, for engines from
    /// [`Engine::new`]).
    pub fn limits(&self) -> &wgpu::Limits {
        &self.inner.limits
    }

    /// Fills the engine's reused output buffers with NaN, so that a test can tell samples a
    /// kernel failed to write from stale ones. Evaluation never needs it.
    ///
    /// # Errors
    /// Device errors as values.
    #[doc(hidden)]
    pub fn poison_scratch(&self) -> Result<(), GpuError> {
        let inner = &self.inner;
        let scratch = lock(&inner.scratch);
        let buffers = scratch.outputs();
        let bytes: u64 = buffers.iter().map(|b| b.size()).sum();
        inner.scoped("filling scratch buffers with NaN", bytes, || {
            for b in buffers {
                let nan = vec![f32::NAN; (b.size() / 4) as usize];
                inner.queue.write_buffer(b, 0, bytemuck::cast_slice(&nan));
            }
        })
    }

    /// Entries in the engine's pipeline cache: one per stage and structure (a field kernel per
    /// model structure, marching cubes' entry points together, …), whatever asked for them.
    pub fn cached_pipelines(&self) -> usize {
        lock(&self.inner.pipelines).len()
    }
}

pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic elsewhere while holding the lock leaves plain data behind; carry on.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// What identifies a compiled pipeline in the engine's cache: the stage's entry points, the
/// layout it was compiled with, and its WGSL (which holds the structure: the model's
/// expression, the kernel form, the constants).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub(crate) struct PipelineKey {
    /// The entry points, in the order their pipelines are returned.
    pub entries: Vec<String>,
    /// The bind-group layout: `derived` from the shader, `field`, or the bindings' types.
    pub layout: String,
    /// The whole source.
    pub source: String,
}

impl Inner {
    /// What the last object of its kind [`park`](Self::park)ed, or a new `T`.
    pub fn unpark<T: Default + Send + 'static>(&self) -> T {
        lock(&self.parked)
            .remove(&std::any::TypeId::of::<T>())
            .and_then(|b| b.downcast::<T>().ok())
            .map_or_else(T::default, |b| *b)
    }

    /// Leaves `t` for the next object of its kind on this engine.
    pub fn park<T: Send + 'static>(&self, t: T) {
        lock(&self.parked).insert(std::any::TypeId::of::<T>(), Box::new(t));
    }

    /// The pipelines of `key`, compiled by `compile` the first time any stage asks for them.
    pub(crate) fn cached(
        &self,
        key: PipelineKey,
        compile: impl FnOnce() -> Result<Vec<wgpu::ComputePipeline>, GpuError>,
    ) -> Result<Vec<wgpu::ComputePipeline>, GpuError> {
        if let Some(p) = lock(&self.pipelines).get(&key) {
            return Ok(p.clone());
        }
        // Compiled outside the lock: another stage may compile meanwhile.
        let pipelines = compile()?;
        lock(&self.pipelines).insert(key, pipelines.clone());
        Ok(pipelines)
    }

    /// The field kernel for `source`, compiled once.
    pub fn pipeline(&self, source: &str) -> Result<wgpu::ComputePipeline, GpuError> {
        let key = PipelineKey {
            entries: vec!["eval_tile".into()],
            layout: "field".into(),
            source: source.to_string(),
        };
        let mut p = self.cached(key, || self.compile_field(source).map(|p| vec![p]))?;
        p.pop()
            .ok_or_else(|| GpuError::model("the field kernel was not compiled"))
    }

    fn compile_field(&self, source: &str) -> Result<wgpu::ComputePipeline, GpuError> {
        self.scoped("compiling the field kernel", source.len() as u64, || {
            let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("cand-gpu eval kernel"),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
            self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("cand-gpu eval pipeline"),
                layout: Some(&self.pipeline_layout),
                module: &module,
                entry_point: Some("eval_tile"),
                compilation_options: Default::default(),
                cache: None,
            })
        })
    }

    /// Fails when the device was lost or an error escaped our scopes.
    pub fn check(&self, what: &str) -> Result<(), GpuError> {
        if let Some(reason) = lock(&self.lost).clone() {
            return Err(GpuError::DeviceLost {
                what: what.to_string(),
                reason,
            });
        }
        if let Some(message) = lock(&self.uncaptured).take() {
            return Err(GpuError::Device {
                what: what.to_string(),
                bytes: 0,
                message,
            });
        }
        Ok(())
    }

    /// Runs `f` inside error scopes, turning what the device reports into a [`GpuError`] that
    /// names `what` and `bytes`.
    pub fn scoped<R>(&self, what: &str, bytes: u64, f: impl FnOnce() -> R) -> Result<R, GpuError> {
        self.check(what)?;
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let internal = self.device.push_error_scope(wgpu::ErrorFilter::Internal);
        let r = f();
        let errors = [
            pollster::block_on(internal.pop()),
            pollster::block_on(validation.pop()),
            pollster::block_on(oom.pop()),
        ];
        self.check(what)?;
        if let Some(e) = errors.into_iter().flatten().next() {
            return Err(match e {
                wgpu::Error::OutOfMemory { .. } => GpuError::OutOfMemory {
                    what: what.to_string(),
                    bytes,
                },
                other => GpuError::Device {
                    what: what.to_string(),
                    bytes,
                    message: other.to_string(),
                },
            });
        }
        Ok(r)
    }

    /// Waits for `submission` (or all work) to finish, within [`WAIT_LIMIT`].
    pub fn wait(&self, what: &str, submission: Option<wgpu::SubmissionIndex>) -> Result<(), GpuError> {
        self.check(what)?;
        let r = self.device.poll(wgpu::PollType::Wait {
            submission_index: submission,
            timeout: Some(WAIT_LIMIT),
        });
        self.check(what)?;
        match r {
            Ok(_) => Ok(()),
            Err(wgpu::PollError::Timeout) => Err(GpuError::Timeout {
                what: what.to_string(),
                seconds: WAIT_LIMIT.as_secs(),
            }),
            // A submission that the queue refused: on a device the application owns (no
            // lost callback of ours) this is how a lost device shows.
            Err(e @ wgpu::PollError::WrongSubmissionIndex(..)) => Err(GpuError::DeviceLost {
                what: what.to_string(),
                reason: format!("the queue refused the work ({e})"),
            }),
        }
    }
}

/// A report of every adapter wgpu finds (name, backend, device type), the one `options`
/// picks, and its key limits and features: the text of `cand-gpu info`.
pub fn adapters_report(options: &EngineOptions) -> String {
    let (_instance, adapters, infos) = enumerate();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "wgpu adapters ({}):",
        if infos.is_empty() {
            "none found".to_string()
        } else {
            infos.len().to_string()
        }
    );
    for (n, (info, compute)) in infos.iter().enumerate() {
        let _ = writeln!(
            s,
            "  [{n}] {} — {:?}, {:?}, driver {}{}",
            info.name,
            info.backend,
            info.device_type,
            format!("{} {}", info.driver, info.driver_info).trim(),
            if *compute {
                ""
            } else {
                " (no compute shaders: not usable)"
            }
        );
    }
    let chosen = match choose(&infos, options.adapter.as_deref()) {
        Ok(i) => i,
        Err(e) => {
            let _ = writeln!(s, "chosen: none: {e}");
            return s;
        }
    };
    let how = if options.adapter.is_some() {
        "by name"
    } else {
        "preferring discrete, integrated, virtual, then CPU"
    };
    let info = &infos[chosen].0;
    let _ = writeln!(s, "chosen: [{chosen}] {} ({how})", info.name);
    let l = adapters[chosen].limits();
    let _ = writeln!(s, "limits:");
    let rows: [(&str, u64); 10] = [
        ("max_buffer_size", l.max_buffer_size),
        ("max_storage_buffer_binding_size", l.max_storage_buffer_binding_size),
        ("max_uniform_buffer_binding_size", l.max_uniform_buffer_binding_size),
        ("max_compute_workgroup_size_x", l.max_compute_workgroup_size_x as u64),
        (
            "max_compute_invocations_per_workgroup",
            l.max_compute_invocations_per_workgroup as u64,
        ),
        (
            "max_compute_workgroups_per_dimension",
            l.max_compute_workgroups_per_dimension as u64,
        ),
        (
            "max_compute_workgroup_storage_size",
            l.max_compute_workgroup_storage_size as u64,
        ),
        (
            "min_uniform_buffer_offset_alignment",
            l.min_uniform_buffer_offset_alignment as u64,
        ),
        (
            "min_storage_buffer_offset_alignment",
            l.min_storage_buffer_offset_alignment as u64,
        ),
        (
            "max_storage_buffers_per_shader_stage",
            l.max_storage_buffers_per_shader_stage as u64,
        ),
    ];
    for (name, v) in rows {
        let _ = writeln!(s, "  {name:<40} {v}");
    }
    let _ = writeln!(
        s,
        "  {:<40} {}..{}",
        "subgroup size", info.subgroup_min_size, info.subgroup_max_size
    );
    let features = adapters[chosen].features();
    let key = [
        ("MAPPABLE_PRIMARY_BUFFERS", wgpu::Features::MAPPABLE_PRIMARY_BUFFERS),
        ("TIMESTAMP_QUERY", wgpu::Features::TIMESTAMP_QUERY),
        ("SUBGROUP", wgpu::Features::SUBGROUP),
        ("SHADER_F16", wgpu::Features::SHADER_F16),
        ("SHADER_F64", wgpu::Features::SHADER_F64),
        ("PIPELINE_CACHE", wgpu::Features::PIPELINE_CACHE),
    ];
    let listed: Vec<String> = key
        .iter()
        .map(|(name, f)| format!("{name} {}", if features.contains(*f) { "yes" } else { "no" }))
        .collect();
    let _ = writeln!(
        s,
        "features: {} ({} in all)",
        listed.join(", "),
        features.iter().count()
    );
    let cfg = KernelConfig::new(&l, info);
    let _ = writeln!(
        s,
        "field kernel: {} lanes per workgroup × {} vec4 blocks per lane, {} KiB uniform windows, streamed tiles up to {} MiB",
        cfg.workgroup,
        cfg.blocks,
        cfg.window_bytes() / 1024,
        cfg.stream_cap() >> 20
    );
    s
}

/// Silences the Vulkan loader's harmless `XDG_RUNTIME_DIR is invalid or not set` lines by
/// pointing the variable at a private, empty directory when it is unset (Linux only).
///
/// Call it at the very start of `main`, before any thread starts: changing the environment
/// while other threads read it is unsound on Linux, so the engine never does it by itself.
pub fn quiet_loader() {
    if cfg!(target_os = "linux") && std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join(format!("cand-gpu-runtime-{}", std::process::id()));
        if std::fs::create_dir_all(&dir).is_ok() {
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            }
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(name: &str, t: wgpu::DeviceType, b: wgpu::Backend) -> wgpu::AdapterInfo {
        wgpu::AdapterInfo {
            name: name.to_string(),
            vendor: 0,
            device: 0,
            device_type: t,
            device_pci_bus_id: String::new(),
            driver: String::new(),
            driver_info: String::new(),
            backend: b,
            subgroup_min_size: 8,
            subgroup_max_size: 8,
            transient_saves_memory: None,
            limit_bucket: None,
        }
    }

    #[test]
    fn adapters_are_chosen_by_type_then_backend_then_name() {
        use wgpu::{Backend as B, DeviceType as T};
        let list = vec![
            (info("llvmpipe (LLVM 15)", T::Cpu, B::Gl), true),
            (info("llvmpipe (LLVM 15)", T::Cpu, B::Vulkan), true),
            (info("Intel UHD", T::IntegratedGpu, B::Vulkan), true),
            (info("NVIDIA H100", T::DiscreteGpu, B::Vulkan), false),
        ];
        assert_eq!(choose(&list, None).unwrap(), 2, "the discrete GPU cannot compute");
        assert_eq!(choose(&list[..2], None).unwrap(), 1, "Vulkan before GL");
        assert_eq!(choose(&list, Some("LLVMPIPE")).unwrap(), 0);
        let err = choose(&list, Some("radeon")).unwrap_err();
        assert!(
            err.to_string().contains("radeon") && err.to_string().contains("Intel UHD"),
            "{err}"
        );
        let none = choose(&[], None).unwrap_err();
        assert!(
            none.to_string().contains("apt-get install mesa-vulkan-drivers"),
            "{none}"
        );
    }
}
