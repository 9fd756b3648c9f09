# make docs: the documentation site into build/site, offline, warnings as errors; a quick report
# first (build/docs-report), whose figures the gallery shows
docs:
	ballplate reproduce --quick --out build/docs-report
	BALLPLATE_DOCS_REPORT=build/docs-report NO_MKDOCS_2_WARNING=1 python -m mkdocs build --strict

.PHONY: docs
