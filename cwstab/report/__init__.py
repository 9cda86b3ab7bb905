"""Figures, Markdown and PDF reports."""
