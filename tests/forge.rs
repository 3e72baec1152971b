//! The envelope as docs/protocol.md documents it, encoded by hand: an
//! outside attacker's encoder, sharing no code with nashtrack-net's.

pub const COORDINATOR: u32 = u32::MAX;

pub enum Payload<'a> {
    Tick(f64),
    Iterate(&'a [f64]),
    Report(&'a [f64], &'a [(u16, u64)]),
    Diverged,
    Stop(bool, &'a str),
    Rejoin(&'a [f64]),
}

fn floats(out: &mut Vec<u8>, x: &[f64]) {
    out.extend((x.len() as u64).to_le_bytes());
    for v in x {
        out.extend(v.to_le_bytes());
    }
}

pub fn envelope(version: u16, run: u64, sender: u32, k: u64, s: u32, p: Payload) -> Vec<u8> {
    let mut out = Vec::with_capacity(128);
    out.extend(version.to_le_bytes());
    out.extend(run.to_le_bytes());
    out.extend(sender.to_le_bytes());
    out.extend(k.to_le_bytes());
    out.extend(s.to_le_bytes());
    match p {
        Payload::Tick(t) => {
            out.extend(0u32.to_le_bytes());
            out.extend(t.to_le_bytes());
        }
        Payload::Iterate(x) => {
            out.extend(1u32.to_le_bytes());
            floats(&mut out, x);
        }
        Payload::Report(x, dropped) => {
            out.extend(2u32.to_le_bytes());
            floats(&mut out, x);
            out.extend((dropped.len() as u64).to_le_bytes());
            for (code, n) in dropped {
                out.extend(code.to_le_bytes());
                out.extend(n.to_le_bytes());
            }
        }
        Payload::Diverged => out.extend(3u32.to_le_bytes()),
        Payload::Stop(ok, reason) => {
            out.extend(4u32.to_le_bytes());
            out.push(ok as u8);
            out.extend((reason.len() as u64).to_le_bytes());
            out.extend(reason.as_bytes());
        }
        Payload::Rejoin(x) => {
            out.extend(5u32.to_le_bytes());
            floats(&mut out, x);
        }
    }
    out
}
