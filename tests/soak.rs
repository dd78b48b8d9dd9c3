//! Long runs (issue #15 item 5): 1 000 frames in one process, N = 8
//! in-process ranks, a different view each frame; the resident set must
//! stay flat (no leak per frame: threads, channels, mappings, buffers).
use comm::partition::Layout;
use kernel::interleave::Filter;

/// Current resident set (VmRSS), bytes.
fn rss() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap();
    let l = s.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
    l.split_whitespace().nth(1).unwrap().parse::<u64>().unwrap() * 1024
}

/// Growth allowed from frame 100 to frame 1 000: allocator and page-cache
/// noise is a few hundred kB (measured); a leak of even 10 kB per frame
/// would add 9 MB.
const SOAK_RSS_GROWTH: u64 = 4 << 20;

#[test]
fn a_thousand_frames_keep_memory_flat() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let prep =
        driver::prepare::prepare_temp(&vol, Layout::new(8, 1).unwrap(), Filter::Tent, 0).unwrap();
    let pool = driver::pool(Some(2)).unwrap();
    let mut curve = Vec::new();
    for k in 0..1000u32 {
        let frame = driver::frame::FrameSpec {
            camera: kernel::camera::CameraSpec {
                az_deg: (k * 37 % 360) as f64,
                el_deg: (k * 13 % 170) as f64 - 85.0,
                projection: if k % 3 == 0 {
                    kernel::camera::Projection::Persp { fov_deg: 30.0 }
                } else {
                    kernel::camera::Projection::Ortho
                },
                width: 48,
                height: 40,
                zoom: 1.0 + (k % 5) as f64 * 0.25,
                up: kernel::camera::DEFAULT_UP,
                roll_deg: 0.0,
                focal: None,
                position: None,
            },
            params: kernel::reference::RenderParams::default(),
            tf: kernel::transfer::TransferFunction::preset("hipip").unwrap(),
            kernel: kernel::paths::KernelOptions::default(),
            precision: [
                driver::frame::Precision::F32,
                driver::frame::Precision::U16,
                driver::frame::Precision::U8,
            ][(k % 3) as usize],
            compositor: Default::default(),
            opacity_correction: true,
            background: comm::pixel::Background::BLACK,
        };
        let r = driver::frame::render_local(prep.path(), &prep.manifest, &frame, &pool).unwrap();
        assert_eq!(r.rgb.len(), 48 * 40 * 3);
        if k % 100 == 99 {
            curve.push(rss());
        }
    }
    let mb: Vec<String> = curve
        .iter()
        .map(|b| format!("{:.1}", *b as f64 / 1e6))
        .collect();
    eprintln!("RSS every 100 frames (MB): {}", mb.join(" "));
    let (first, last) = (curve[0], *curve.last().unwrap());
    assert!(
        last <= first + SOAK_RSS_GROWTH,
        "RSS grew from {first} to {last} bytes over 900 frames: {mb:?}"
    );
}
