"""Image files: linear EXR with metadata, tonemapped PNG; every write is atomic."""
