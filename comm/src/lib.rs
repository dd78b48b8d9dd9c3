//! ivr communication layer (placeholder until the pipeline lands).

/// Errors of the communication layer.
#[derive(Debug, thiserror::Error)]
pub enum CommError {
    #[error("rank {rank}: {msg}")]
    Rank { rank: usize, msg: String },
}
