"""Files: atomic writes, output file names, and reading a grasp file back."""
