//! Choosing and opening a wgpu adapter. Honours WGPU_BACKEND (vulkan, gl, ...; via
//! `InstanceDescriptor::new_without_display_handle_from_env`), WGPU_ADAPTER_NAME (a case-insensitive substring of the
//! adapter's name; no match is an error listing what exists) and WGPU_POWER_PREF (low / high), and
//! otherwise prefers a real GPU: discrete, then integrated, virtual, other, and a software (CPU) adapter last.
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use crate::bank::GpuError;

/// An opened device with what the engine needs to know about it. A clone shares the device, its queue and
/// its error list.
#[derive(Clone)]
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter it was opened on.
    pub info: wgpu::AdapterInfo,
    /// The limits the device was opened with.
    pub limits: wgpu::Limits,
    /// Uncaptured validation errors and device loss, checked after every poll.
    pub errors: Arc<Mutex<Vec<GpuError>>>,
}

impl GpuContext {
    /// "NAME (TYPE, BACKEND)", e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Cpu, Vulkan)".
    pub fn describe(&self) -> String {
        describe(&self.info)
    }
    /// Whether the adapter runs on the CPU (llvmpipe, SwiftShader).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }
    /// Waits for submission `index` (None: everything submitted) up to `timeout`; an uncaptured error
    /// or device loss reported meanwhile comes first.
    pub fn wait(&self, index: Option<wgpu::SubmissionIndex>, timeout: Duration) -> Result<(), GpuError> {
        let r = self.device.poll(wgpu::PollType::Wait { submission_index: index, timeout: Some(timeout) });
        if let Some(e) = self.take_error() {
            return Err(e);
        }
        match r {
            Ok(_) => Ok(()),
            Err(wgpu::PollError::Timeout) => Err(GpuError::Timeout(timeout)),
            Err(e) => Err(GpuError::DeviceLost(e.to_string())),
        }
    }

    /// Maps the mappable `dst` once submission `idx` is done and copies its first `bytes` out; also
    /// returns when the wait ended (before the copy), for the engines' timing.
    pub fn map_and_copy(
        &self,
        dst: &wgpu::Buffer,
        bytes: u64,
        idx: wgpu::SubmissionIndex,
        timeout: Duration,
    ) -> Result<(Vec<u8>, Instant), GpuError> {
        let (tx, rx) = mpsc::channel();
        dst.slice(..bytes).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait(Some(idx), timeout)?;
        let waited = Instant::now();
        match rx.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(GpuError::Map(e.to_string())),
            Err(_) => return Err(GpuError::Map("the map callback did not run after the poll".into())),
        }
        let out = dst.slice(..bytes).get_mapped_range().map_err(|e| GpuError::Map(e.to_string()))?.to_vec();
        dst.unmap();
        Ok((out, waited))
    }

    /// Copies `bytes` of `src` from `offset` into a fresh mappable buffer and returns them as f32 values
    /// (a `Vec<u8>` carries no 4-byte alignment, so the bytes are read, not cast in place).
    pub fn read_back(&self, src: &wgpu::Buffer, offset: u64, bytes: u64, timeout: Duration) -> Result<Vec<f32>, GpuError> {
        let dst = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(src, offset, &dst, 0, bytes);
        let idx = self.queue.submit([enc.finish()]);
        let (raw, _) = self.map_and_copy(&dst, bytes, idx, timeout)?;
        Ok(raw.chunks_exact(4).map(|b| f32::from_ne_bytes([b[0], b[1], b[2], b[3]])).collect())
    }

    /// The first error reported since the last call, if any.
    pub fn take_error(&self) -> Option<GpuError> {
        let mut e = self.errors.lock().unwrap_or_else(|p| p.into_inner());
        if e.is_empty() {
            None
        } else {
            Some(e.remove(0))
        }
    }
}

/// "NAME (TYPE, BACKEND)" of an adapter.
pub fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend)
}

fn rank(t: wgpu::DeviceType, low_power: bool) -> u32 {
    use wgpu::DeviceType::*;
    match (t, low_power) {
        (DiscreteGpu, false) | (IntegratedGpu, true) => 0,
        (IntegratedGpu, false) | (DiscreteGpu, true) => 1,
        (VirtualGpu, _) => 2,
        (Other, _) => 3,
        (Cpu, _) => 4,
    }
}

/// What a bank needs: compute shaders and four storage buffers per stage (the downlevel minimum).
fn unsuitable(a: &wgpu::Adapter) -> Option<String> {
    if !a.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS) {
        return Some("no compute shaders".into());
    }
    let l = a.limits();
    if l.max_storage_buffers_per_shader_stage < 4 {
        return Some(format!("max_storage_buffers_per_shader_stage = {} (needs 4)", l.max_storage_buffers_per_shader_stage));
    }
    if l.max_compute_workgroup_size_x < 256 || l.max_compute_invocations_per_workgroup < 256 {
        return Some(format!("max workgroup size {} (needs 256)", l.max_compute_invocations_per_workgroup));
    }
    if l.max_compute_workgroup_storage_size < 12 * 1024 {
        return Some(format!("max_compute_workgroup_storage_size = {} (needs 12288)", l.max_compute_workgroup_storage_size));
    }
    None
}

/// Mesa's Vulkan drivers print "error: XDG_RUNTIME_DIR is invalid or not set" on every instance when the
/// variable is unset (headless machines, CI). If it is unset, point it at a private 0700 folder in the temp
/// dir, for this process only, once. It sets an environment variable, which is sound only while no other
/// thread runs (another thread's `getenv` may read the environment as it changes): the binary calls it
/// first thing in `main`; a library user who wants it calls it as early.
pub fn quiet_xdg_runtime_dir() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
            return;
        }
        let user = std::env::var("USER").unwrap_or_else(|_| "user".into());
        let d = std::env::temp_dir().join(format!("mmae-xdg-{user}"));
        if std::fs::create_dir_all(&d).is_ok() {
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o700));
            }
            std::env::set_var("XDG_RUNTIME_DIR", &d);
        }
    });
}

/// The context [`open`] gives, opened once and handed out again while the variables that choose it
/// (WGPU_BACKEND, WGPU_ADAPTER_NAME, WGPU_POWER_PREF) stay the same and it has reported no error: for runs
/// that build many banks (the attitude search builds dozens a round, each of which would otherwise
/// enumerate the adapters and open a device).
pub fn open_shared() -> Result<GpuContext, GpuError> {
    static SHARED: Mutex<Option<(String, GpuContext)>> = Mutex::new(None);
    let key = ["WGPU_BACKEND", "WGPU_ADAPTER_NAME", "WGPU_POWER_PREF"].map(|v| std::env::var(v).unwrap_or_default()).join("\u{1}");
    let mut shared = SHARED.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((k, c)) = shared.as_ref() {
        if *k == key && c.errors.lock().unwrap_or_else(|p| p.into_inner()).is_empty() {
            return Ok(c.clone());
        }
    }
    let c = open()?;
    *shared = Some((key, c.clone()));
    Ok(c)
}

/// Picks an adapter as the module docs say and opens a device with the adapter's own limits.
pub fn open() -> Result<GpuContext, GpuError> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let wanted = std::env::var("WGPU_ADAPTER_NAME").ok().filter(|s| !s.is_empty()).map(|s| s.to_lowercase());
    if let (true, Some(w)) = (adapters.is_empty(), &wanted) {
        return Err(GpuError::AdapterNotFound { wanted: w.clone(), available: vec!["none".into()] });
    }
    if adapters.is_empty() {
        return Err(GpuError::NoAdapter(
            "wgpu found no adapter (no Vulkan or GL driver; for a software adapter install Debian's mesa-vulkan-drivers)".into(),
        ));
    }
    let names: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
    let low_power = wgpu::PowerPreference::from_env() == Some(wgpu::PowerPreference::LowPower);
    let mut rejected = Vec::new();
    let mut candidates: Vec<wgpu::Adapter> = Vec::new();
    for a in adapters {
        let info = a.get_info();
        if let Some(w) = &wanted {
            if !info.name.to_lowercase().contains(w.as_str()) {
                continue;
            }
        }
        match unsuitable(&a) {
            Some(why) => rejected.push(format!("{}: {why}", describe(&info))),
            None => candidates.push(a),
        }
    }
    if candidates.is_empty() {
        return Err(match wanted {
            Some(w) if rejected.is_empty() => GpuError::AdapterNotFound { wanted: w, available: names },
            _ => GpuError::Unsuitable(rejected.join("; ")),
        });
    }
    let gl_last = |b: wgpu::Backend| u32::from(b == wgpu::Backend::Gl);
    candidates.sort_by_key(|a| {
        let i = a.get_info();
        (rank(i.device_type, low_power), gl_last(i.backend))
    });
    let adapter = candidates.swap_remove(0);
    let info = adapter.get_info();
    let limits = adapter.limits();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("mmae bank"),
        required_features: wgpu::Features::empty(),
        required_limits: limits.clone(),
        experimental_features: Default::default(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: Default::default(),
    }))
    .map_err(|e| GpuError::RequestDevice(format!("{}: {e}", describe(&info))))?;
    let errors: Arc<Mutex<Vec<GpuError>>> = Arc::default();
    let sink = errors.clone();
    device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
        sink.lock().unwrap_or_else(|p| p.into_inner()).push(GpuError::Validation(e.to_string()));
    }));
    let sink = errors.clone();
    device.set_device_lost_callback(move |reason, msg| {
        sink.lock().unwrap_or_else(|p| p.into_inner()).push(GpuError::DeviceLost(format!("{reason:?}: {msg}")));
    });
    Ok(GpuContext { device, queue, info, limits, errors })
}
