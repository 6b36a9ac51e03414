/****************************************************************************
* fairspline: MeshLab bridge plugin. GPL-3.0-or-later.                       *
* The API spellings that differ between the MeshLab versions the plugin is   *
* built for (FAIRSPLINE_MESHLAB_API 2020: MeshLab 2020.09, 2022: MeshLab     *
* 2022.02 and later, 2025.07 and the pymeshlab 2025.7 wheel), in one place,  *
* so that the .cpp files use one spelling and only the filter interface      *
* itself (whose virtual signatures differ) stays under #if.                  *
****************************************************************************/
#ifndef FAIRSPLINE_COMPAT_H
#define FAIRSPLINE_COMPAT_H

#ifndef FAIRSPLINE_MESHLAB_API
#define FAIRSPLINE_MESHLAB_API 2020
#endif

#if FAIRSPLINE_MESHLAB_API >= 2022
#include <common/plugins/interfaces/filter_plugin.h>
#else
#include <common/interfaces.h>
#endif

#include <string>

namespace fscompat {

#if FAIRSPLINE_MESHLAB_API >= 2022

typedef FilterPlugin FilterBase;       // the filter interface
typedef FilterPlugin::ActionIDType FilterId;  // a filter's id in the plugin
typedef RichPercentage RichLength;     // a length shown as a percentage of the bounding-box diagonal
typedef RichFileSave RichOutputFile;   // a file the filter writes
// meshlabserver 2020.09 prints callback texts as they come, without a newline; newer hosts do not
const char *const CB_END = "";

// the filter dialog scrolls (so it can show the whole info text)
const bool DIALOG_SCROLLS = true;
// the host reads the colouring filter classes as "this filter recolours the current layer"
const bool COLOURING_CLASS_RECOLOURS_INPUT = false;
// VCG's PLY importer can read named vertex properties into per-vertex attributes
const bool PLY_READS_ATTRIBUTES = true;

inline void enableComponents(MeshModel &mm, int ioMask) { mm.enable(ioMask); }
inline void updateBoxAndNormals(MeshModel &mm) { mm.updateBoxAndNormals(); }
inline void deleteLayer(MeshDocument &md, MeshModel *mm) { md.delMesh(mm->id()); }
/** Asks the PLY importer to read the float vertex property `name` into an attribute of `mesh`. */
template <class Mesh, class Info>
void readPlyVertexAttribute(Mesh &mesh, Info &pi, const std::string &name)
{
	vcg::tri::Allocator<Mesh>::template AddPerVertexAttribute<float>(mesh, name);
	pi.AddPerVertexFloatAttribute(name);
}

#else

typedef MeshFilterInterface FilterBase;
typedef MeshFilterInterface::FilterIDType FilterId;
typedef RichAbsPerc RichLength;
typedef RichSaveFile RichOutputFile;
const char *const CB_END = "\n";
const bool DIALOG_SCROLLS = false;
// MeshLab 2020.09 enables vertex colour on the current layer after every run of such a filter, failed
// ones included, which turned the input scan white
const bool COLOURING_CLASS_RECOLOURS_INPUT = true;
const bool PLY_READS_ATTRIBUTES = false;

inline void enableComponents(MeshModel &mm, int ioMask) { mm.Enable(ioMask); }
inline void updateBoxAndNormals(MeshModel &mm) { mm.UpdateBoxAndNormals(); }
inline void deleteLayer(MeshDocument &md, MeshModel *mm) { md.delMesh(mm); }
template <class Mesh, class Info>
void readPlyVertexAttribute(Mesh &, Info &, const std::string &) {}

#endif

}  // namespace fscompat

#endif
