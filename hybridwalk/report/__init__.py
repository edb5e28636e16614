"""The report: certificate.json (and a walk's summary.json) rendered as Markdown, HTML and PNG.

Rendered from the files alone, never from live objects, so anyone can rebuild a report.
"""
