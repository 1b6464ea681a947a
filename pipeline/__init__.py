"""Orchestration: config, lake, stage graph, Ray runtime, CLI."""
