"""Prompt generation, LLM backends, decision parsing; reasoner node."""
