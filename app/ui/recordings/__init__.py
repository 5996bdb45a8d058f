"""The Recordings tab: recordings, demonstrations, segmentation, uploads, curation."""
