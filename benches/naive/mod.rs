//! What the naive yardstick kernels share (benches/naive_kernel.rs, benches/naive_machines.rs):
//! one dispatch per submission over read-only lane constants and a read-write state per lane,
//! the states read back after the last.

use wgpu::util::DeviceExt;

/// Runs `pipeline` (binding 0: a uniform `R`, 1: `lanes`, 2: `state_bytes` of zeroed states)
/// over `n` lanes, one submission per uniform of `submissions`; the states after the last.
pub fn run_kernel<R: bytemuck::Pod>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    pipeline: &wgpu::ComputePipeline,
    n: usize,
    lanes: &[u8],
    state_bytes: u64,
    submissions: &[R],
) -> Vec<u8> {
    let d = device;
    let lanes = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("naive.lanes"),
        contents: lanes,
        usage: wgpu::BufferUsages::STORAGE,
    });
    let states = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("naive.states"),
        contents: &vec![0u8; state_bytes as usize],
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
    });
    let read = d.create_buffer(&wgpu::BufferDescriptor {
        label: Some("naive.readback"),
        size: state_bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let uniform = d.create_buffer(&wgpu::BufferDescriptor {
        label: Some("naive.run"),
        size: std::mem::size_of::<R>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("naive.bind_group"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[entry(0, &uniform), entry(1, &lanes), entry(2, &states)],
    });
    for (k, r) in submissions.iter().enumerate() {
        queue.write_buffer(&uniform, 0, bytemuck::bytes_of(r));
        let mut enc = d.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups((n as u32).div_ceil(64), 1, 1);
        }
        if k + 1 == submissions.len() {
            enc.copy_buffer_to_buffer(&states, 0, &read, 0, state_bytes);
        }
        queue.submit([enc.finish()]);
        d.poll(wgpu::PollType::wait_indefinitely()).expect("poll");
    }
    let slice = read.slice(..);
    slice.map_async(wgpu::MapMode::Read, |r| r.expect("map"));
    d.poll(wgpu::PollType::wait_indefinitely()).expect("poll");
    slice.get_mapped_range().expect("mapped").to_vec()
}

fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}
