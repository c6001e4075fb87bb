"""LaST-HD vision-language-action model: training, correction, inference (later issues)."""
