"""What a run leaves: the rerun recording, the summary and its metrics."""
