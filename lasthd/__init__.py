"""LaST-HD vision-language-action model (training, correction, inference). Filled in by later issues."""
