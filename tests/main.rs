// Mesh writers: every format written and read back (vtkio or independent parsers).
mod formats;
