//! The latency benchmark's baseline: the least a program can do to answer a CAN frame. It
//! receives a frame on a SocketCAN interface and at once sends one back with the same data
//! under the reply ID; nothing else (no decoding, no checks, no state).
//!
//! `can-echo --iface vcan0 --trigger 0x080 --reply 0x7f0`: the kernel filter passes only the
//! trigger ID, so the program wakes for those frames alone. Real-time priority is the caller's
//! choice (e.g. `chrt -f 50 can-echo ...`), so it can match the program it is compared with.

use anyhow::Context;
use clap::Parser;
use socketcan::{CanFilter, CanFrame, EmbeddedFrame, Socket, SocketOptions, StandardId};

fn hex_id(s: &str) -> Result<u16, String> {
    let t = s.trim_start_matches("0x").trim_start_matches("0X");
    let v = u16::from_str_radix(t, 16).map_err(|e| format!("{s}: {e}"))?;
    if v > 0x7ff {
        return Err(format!("{s}: not an 11-bit ID"));
    }
    Ok(v)
}

#[derive(Parser, Debug)]
#[command(about = "Answer each CAN frame with the trigger ID at once: the latency baseline")]
struct Args {
    /// SocketCAN interface.
    #[arg(long, default_value = "vcan0")]
    iface: String,
    /// The 11-bit ID (hex) to answer.
    #[arg(long, value_parser = hex_id)]
    trigger: u16,
    /// The 11-bit ID (hex) of the answer.
    #[arg(long, value_parser = hex_id)]
    reply: u16,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    anyhow::ensure!(
        args.trigger != args.reply,
        "the reply ID must differ from the trigger ID"
    );
    let socket = socketcan::CanSocket::open(&args.iface)
        .with_context(|| format!("cannot open CAN interface {}", args.iface))?;
    socket.set_filters(&[CanFilter::new(u32::from(args.trigger), 0x7ff)])?;
    let reply = StandardId::new(args.reply).context("reply ID")?;
    loop {
        let frame = socket.read_frame()?;
        if let CanFrame::Data(f) = frame
            && !f.is_extended()
        {
            let out = CanFrame::new(reply, f.data()).context("reply frame")?;
            socket.write_frame(&out)?;
        }
    }
}
