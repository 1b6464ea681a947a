"""torchsaber."""
