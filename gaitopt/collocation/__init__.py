"""Transcription layer: the only place that creates NLP decision variables."""
