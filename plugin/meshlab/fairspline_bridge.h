/****************************************************************************
* fairspline: MeshLab bridge plugin. GPL-3.0-or-later.                       *
* The engine runners: the layer goes to the Python engine, the result layers *
* come back (nothing is added to the document here).                         *
*   in this process  when the host already runs Python (pymeshlab): the      *
*                    engine's fairspline.doors.bridge.run_in_memory is       *
*                    called through the Python C API, found at run time      *
*                    (fairspline_inprocess.cpp), with the layers in memory   *
*   a subprocess     elsewhere (the MeshLab GUI, meshlabserver):             *
*                    <python> -m fairspline.doors.bridge with PLY files      *
*                    (fairspline_bridge.cpp)                                 *
* FAIRSPLINE_ENGINE=subprocess makes pymeshlab use the subprocess too.       *
****************************************************************************/
#ifndef FAIRSPLINE_BRIDGE_H
#define FAIRSPLINE_BRIDGE_H

#include "fairspline_compat.h"

#include <QJsonObject>
#include <QString>
#include <QStringList>

#include <memory>
#include <string>
#include <vector>

namespace fairspline {

enum class Failure { None, BadInput, Internal, Cancelled };

inline const char *failureName(Failure k)
{
	switch (k) {
	case Failure::BadInput: return "bad_input";
	case Failure::Cancelled: return "cancelled";
	default: return "internal";
	}
}

/** What the run produced: log lines, an error, the layers read back and the measures. */
struct BridgeResult
{
	QString error;
	Failure kind = Failure::None;
	QStringList log;
	struct Layer
	{
		QString name;
		std::unique_ptr<CMeshO> mesh;
		int mask = 0;
		std::vector<std::string> attributes;  // per-vertex float attributes (curvature_mean, ...)
	};
	std::vector<Layer> layers;
	QJsonObject measures;
	QString engine;  // "in-process" or "subprocess": where the engine ran

	void fail(Failure k, const QString &message)
	{
		kind = k;
		error = message;
		layers.clear();
	}
};

/** Runs filter `filterName` (the catalogue's name; `menuName` titles the GUI's progress dialog) on
 *  mesh m, which it only reads: in this process's Python when there is one, else as a subprocess.
 *  Never throws; r.error is empty on success. */
void runEngine(const char *filterName, const char *menuName, const QJsonObject &params, const MeshModel &m,
               vcg::CallBackPos *cb, BridgeResult &r);

/** The subprocess: `<python> -m fairspline.doors.bridge` on a PLY of m. */
void runBridge(const char *filterName, const char *menuName, const QJsonObject &params, const MeshModel &m,
               vcg::CallBackPos *cb, BridgeResult &r);

/** The engine in this process's Python interpreter; false (and r untouched) when there is none, it is
 *  not wanted (FAIRSPLINE_ENGINE=subprocess) or it cannot import fairspline (a log line says so). */
bool runInProcess(const char *filterName, const QJsonObject &params, const MeshModel &m, vcg::CallBackPos *cb,
                  BridgeResult &r);

}  // namespace fairspline

#endif
