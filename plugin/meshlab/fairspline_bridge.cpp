/****************************************************************************
* fairspline: MeshLab bridge plugin. GPL-3.0-or-later.                       *
* The subprocess runner (see fairspline_bridge.h): the current layer is      *
* written to a temporary PLY, `<python> -m fairspline.doors.bridge <filter>  *
* --input --output --params --report` runs on it, and the PLY layers it      *
* writes are read back. Used where no Python runs in the host (the MeshLab   *
* GUI, meshlabserver); progress comes as PROGRESS lines on its stdout.       *
****************************************************************************/
#include "fairspline_bridge.h"

#include <QApplication>
#include <QCoreApplication>
#include <QDir>
#include <QElapsedTimer>
#include <QFile>
#include <QFileInfo>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonValue>
#include <QMainWindow>
#include <QPointer>
#include <QProcess>
#include <QProcessEnvironment>
#include <QProgressDialog>
#include <QStatusBar>
#include <QTemporaryDir>
#include <QThread>

#include <set>

#include <wrap/io_trimesh/export_ply.h>
#include <wrap/io_trimesh/import_ply.h>

#ifndef FAIRSPLINE_DEFAULT_PYTHON
#define FAIRSPLINE_DEFAULT_PYTHON "python3"
#endif
#ifndef FAIRSPLINE_DEFAULT_PYTHONPATH
#define FAIRSPLINE_DEFAULT_PYTHONPATH ""
#endif
#ifndef FAIRSPLINE_DEFAULT_TIMEOUT
#define FAIRSPLINE_DEFAULT_TIMEOUT 600
#endif

namespace fairspline {

namespace {

QString lastLines(const QString &text, int n)
{
	QStringList lines = text.split(QChar(10), Qt::SkipEmptyParts);
	while (lines.size() > n)
		lines.removeFirst();
	return lines.join(" | ");
}

int timeoutSeconds(QStringList &log)
{
	const QByteArray env = qgetenv("FAIRSPLINE_TIMEOUT");
	if (!env.isEmpty()) {
		bool ok = false;
		double t = env.toDouble(&ok);
		if (ok && t > 0)
			return int(t + 0.999);
		log << QString("fairspline: FAIRSPLINE_TIMEOUT=%1 is not a positive number of seconds; using %2 s")
		           .arg(QString::fromUtf8(env)).arg(FAIRSPLINE_DEFAULT_TIMEOUT);
	}
	return FAIRSPLINE_DEFAULT_TIMEOUT;
}

/** The float/double vertex properties of a PLY header that are not VCG's own: our per-vertex
 *  attributes (curvature_mean, ...), which VCG reads only when asked for by name. */
std::vector<std::string> customVertexProperties(const QString &path)
{
	static const std::set<std::string> known = {
		"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue", "alpha", "quality", "radius",
		"texture_u", "texture_v", "u", "v", "s", "t", "confidence", "intensity", "scalar", "flags"};
	std::vector<std::string> out;
	QFile f(path);
	if (!f.open(QIODevice::ReadOnly))
		return out;
	bool inVertex = false;
	for (int n = 0; n < 1000 && !f.atEnd(); ++n) {
		const QList<QByteArray> w = f.readLine(4096).trimmed().split(' ');
		if (w.isEmpty() || w[0] == "end_header")
			break;
		if (w[0] == "element")
			inVertex = w.size() > 1 && w[1] == "vertex";
		else if (inVertex && w[0] == "property" && w.size() == 3 &&
		         (w[1] == "float" || w[1] == "float32" || w[1] == "double" || w[1] == "float64") &&
		         !known.count(w[2].toStdString()))
			out.push_back(w[2].toStdString());
	}
	return out;
}

/** Keeps the MeshLab GUI alive while the engine runs: events are processed, and a window-modal
 *  progress dialog (which also keeps the user from starting other work meanwhile) offers Cancel.
 *  Inactive outside the GUI (meshlabserver, pymeshlab, the test host), where the host's callback
 *  is the only channel. */
class GuiWait
{
public:
	explicit GuiWait(const QString &filterName) : title("fairspline: " + filterName)
	{
		QApplication *app = qobject_cast<QApplication *>(QCoreApplication::instance());
		if (!app || QThread::currentThread() != app->thread())
			return;
		for (QWidget *w : QApplication::topLevelWidgets())
			if (qobject_cast<QMainWindow *>(w) && w->isVisible()) {
				mainWindow = w;
				break;
			}
	}
	~GuiWait()
	{
		delete dialog.data();
		// the host's callback left our last stage ("tessellating 63 %") in the status bar; after a
		// Cancel or an error nothing else replaces it
		if (auto *w = qobject_cast<QMainWindow *>(mainWindow.data()))
			w->statusBar()->clearMessage();
	}
	bool available() const { return !mainWindow.isNull(); }

	/** Shows the dialog once the run has lasted a moment, updates it and processes events. */
	void tick(qint64 elapsedMs, int percent, const QString &text)
	{
		if (!mainWindow)
			return;
		if (!dialog && elapsedMs >= 700) {
			dialog = new QProgressDialog(mainWindow);
			dialog->setWindowTitle(title);
			dialog->setObjectName("fairspline-progress");
			dialog->setWindowModality(Qt::WindowModal);
			dialog->setAutoClose(false);
			dialog->setAutoReset(false);
			dialog->setMinimumDuration(0);
			dialog->setRange(0, 100);
			dialog->setMinimumWidth(420);
			dialog->show();
		}
		if (dialog) {
			dialog->setLabelText(QString("%1\n%2 s").arg(text).arg(elapsedMs / 1000));
			dialog->setValue(qBound(0, percent, 99));
		}
		QCoreApplication::processEvents(QEventLoop::AllEvents, 30);
	}
	bool cancelled() const { return dialog && dialog->wasCanceled(); }

private:
	QString title;
	QPointer<QWidget> mainWindow;
	QPointer<QProgressDialog> dialog;
};

/** Stops the engine: SIGTERM, then SIGKILL if it does not go. */
void stopProcess(QProcess &proc)
{
	if (proc.state() == QProcess::NotRunning)
		return;
	proc.terminate();
	if (!proc.waitForFinished(3000)) {
		proc.kill();
		proc.waitForFinished(5000);
	}
}

}  // namespace

void runBridge(const char *filterName, const char *menuName, const QJsonObject &params, const MeshModel &m,
               vcg::CallBackPos *cb, BridgeResult &r)
{
	QTemporaryDir tmp(QDir::tempPath() + "/fairspline-XXXXXX");  // removed when it goes out of scope
	if (!tmp.isValid()) {
		r.fail(Failure::Internal, "cannot create a temporary folder in " + QDir::tempPath());
		return;
	}
	const QString inPath = tmp.filePath("input.ply");
	const QString outPath = tmp.filePath("output.ply");
	const QString paramsPath = tmp.filePath("params.json");
	const QString reportPath = tmp.filePath("report.json");
	bool cancelRequested = false;
	auto report = [&](int percent, const QString &text) {
		if (cb && !cb(percent, qUtf8Printable("fairspline: " + text + fscompat::CB_END)))
			cancelRequested = true;  // a host whose callback returns false asks us to stop
	};

	// 1. the current layer -> binary PLY (vertices, faces, edges, colour, quality, camera); the
	//    exporter reads the mesh and writes only the components the layer already has
	report(1, "writing the layer");
	int mask = vcg::tri::io::Mask::IOM_VERTCOORD;
	if (m.cm.fn > 0) mask |= vcg::tri::io::Mask::IOM_FACEINDEX;
	if (m.cm.en > 0) mask |= vcg::tri::io::Mask::IOM_EDGEINDEX;
	if (m.hasDataMask(MeshModel::MM_VERTCOLOR)) mask |= vcg::tri::io::Mask::IOM_VERTCOLOR;
	if (m.hasDataMask(MeshModel::MM_VERTQUALITY)) mask |= vcg::tri::io::Mask::IOM_VERTQUALITY;
	if (m.cm.shot.IsValid()) mask |= vcg::tri::io::Mask::IOM_CAMERA;
	// (2020.09's vcglib declares Save with a non-const mesh; it only reads it)
	int err = vcg::tri::io::ExporterPLY<CMeshO>::Save(const_cast<CMeshO &>(m.cm), qUtf8Printable(inPath), mask, true);
	if (err != 0) {
		r.fail(Failure::Internal, QString("cannot write the layer to %1: %2").arg(inPath)
		                              .arg(vcg::tri::io::ExporterPLY<CMeshO>::ErrorMsg(err)));
		return;
	}
	{
		QFile pf(paramsPath);
		if (!pf.open(QIODevice::WriteOnly) || pf.write(QJsonDocument(params).toJson()) < 0) {
			r.fail(Failure::Internal, "cannot write " + paramsPath);
			return;
		}
	}

	// 2. the interpreter and its environment (FAIRSPLINE_PYTHON, FAIRSPLINE_PYTHONPATH override the
	//    build's defaults; fairspline.meshlab sets both to the importing interpreter and package)
	QProcessEnvironment env = QProcessEnvironment::systemEnvironment();
	QString python = env.value("FAIRSPLINE_PYTHON");
	if (python.isEmpty())
		python = QString::fromUtf8(FAIRSPLINE_DEFAULT_PYTHON);
	QString packagePath = env.value("FAIRSPLINE_PYTHONPATH");
	if (packagePath.isEmpty())
		packagePath = QString::fromUtf8(FAIRSPLINE_DEFAULT_PYTHONPATH);
	if (!packagePath.isEmpty() && QFileInfo(packagePath + "/fairspline").isDir()) {
		const QString old = env.value("PYTHONPATH");
		env.insert("PYTHONPATH", old.isEmpty() ? packagePath : packagePath + QDir::listSeparator() + old);
	}
	env.insert("PYTHONUNBUFFERED", "1");
	const int timeout = timeoutSeconds(r.log);

	QProcess proc;
	proc.setProcessEnvironment(env);
	proc.setWorkingDirectory(tmp.path());
	const QStringList args = {"-m", "fairspline.doors.bridge", QString::fromUtf8(filterName),
	                          "--input", inPath, "--output", outPath,
	                          "--params", paramsPath, "--report", reportPath};
	proc.start(python, args);
	if (!proc.waitForStarted(30000)) {
		r.fail(Failure::Internal, QString("cannot start the Python engine '%1': %2 (set FAIRSPLINE_PYTHON to an "
		                                  "interpreter that can import fairspline)").arg(python, proc.errorString()));
		return;
	}

	// 3. relay PROGRESS lines, keep the GUI alive, collect stderr, honour cancel and the timeout
	GuiWait gui(QString::fromUtf8(menuName));
	QElapsedTimer clock;
	clock.start();
	qint64 lastCallback = 0;
	int percent = 5;
	QString text = "starting the Python engine";
	QString lastText;
	QByteArray outBuf, errBuf;
	int otherLines = 0;
	auto drain = [&]() {
		outBuf += proc.readAllStandardOutput();
		errBuf += proc.readAllStandardError();
		int nl;
		while ((nl = outBuf.indexOf('\n')) >= 0) {
			const QString line = QString::fromUtf8(outBuf.left(nl)).trimmed();
			outBuf.remove(0, nl + 1);
			if (line.startsWith("PROGRESS ")) {
				const QString rest = line.mid(9);
				const int sp = rest.indexOf(' ');
				bool ok = false;
				const double pct = (sp < 0 ? rest : rest.left(sp)).toDouble(&ok);
				const QString said = sp < 0 ? QString() : rest.mid(sp + 1).trimmed();
				if (!ok)
					continue;
				percent = qBound(5, int(5 + 0.9 * pct), 95);
				// "done" is the plugin's to say, once, after the layers are in the document
				if (!said.isEmpty() && said != "done" && said != lastText) {
					text = lastText = said;
					report(percent, text);
					lastCallback = clock.elapsed();
				}
			} else if (!line.isEmpty() && otherLines++ < 200) {
				r.log << "fairspline: " + line;
			}
		}
		if (outBuf.size() > (1 << 20)) outBuf.clear();            // a runaway line: drop it
		if (errBuf.size() > (1 << 20)) errBuf = errBuf.right(1 << 19);
	};
	bool timedOut = false;
	while (proc.state() != QProcess::NotRunning) {
		proc.waitForFinished(gui.available() ? 30 : 100);
		drain();
		const qint64 now = clock.elapsed();
		gui.tick(now, percent, text);
		if (now - lastCallback >= 1000) {  // the host's callback may process events or ask us to stop
			report(percent, text);
			lastCallback = now;
		}
		if (gui.cancelled() || cancelRequested) {
			stopProcess(proc);
			r.fail(Failure::Cancelled, "cancelled; the Python engine was stopped and the document is unchanged");
			return;
		}
		if (now > qint64(timeout) * 1000) {
			timedOut = true;
			stopProcess(proc);
			break;
		}
	}
	drain();
	if (!outBuf.isEmpty()) { outBuf += '\n'; drain(); }

	const QString stderrText = QString::fromUtf8(errBuf);
	QString errorLine;
	for (const QString &line : stderrText.split('\n'))
		if (line.startsWith("ERROR "))
			errorLine = line.mid(6).trimmed();
	if (timedOut) {
		r.fail(Failure::Internal, QString("the Python engine did not finish within %1 s and was stopped "
		                                  "(set FAIRSPLINE_TIMEOUT to allow longer)").arg(timeout));
		return;
	}
	if (proc.exitStatus() == QProcess::CrashExit) {
		r.fail(Failure::Internal, QString("the Python engine crashed (%1)%2").arg(proc.errorString())
		                              .arg(stderrText.trimmed().isEmpty() ? QString() : ": " + lastLines(stderrText, 3)));
		return;
	}
	if (proc.exitCode() != 0) {
		// the bridge's protocol: exit 2 with an ERROR line for bad input or parameters
		const Failure k = (proc.exitCode() == 2 && !errorLine.isEmpty()) ? Failure::BadInput : Failure::Internal;
		r.fail(k, !errorLine.isEmpty() ? errorLine
		          : QString("the Python engine failed with exit code %1%2").arg(proc.exitCode())
		                .arg(stderrText.trimmed().isEmpty() ? QString() : ": " + lastLines(stderrText, 5)));
		return;
	}

	// 4. the report and the layers it lists; anything unexpected is an error, nothing is added yet
	report(96, "reading the result");
	QFile rf(reportPath);
	if (!rf.open(QIODevice::ReadOnly)) {
		r.fail(Failure::Internal, "the Python engine wrote no report (" + reportPath + ")");
		return;
	}
	QJsonParseError perr;
	const QJsonDocument doc = QJsonDocument::fromJson(rf.read(16 << 20), &perr);
	if (perr.error != QJsonParseError::NoError || !doc.isObject() || !doc.object().value("layers").isArray()) {
		r.fail(Failure::Internal, "the Python engine's report is not valid: " +
		       (perr.error != QJsonParseError::NoError ? perr.errorString() : QString("no 'layers' list")));
		return;
	}
	const QJsonObject reportJson = doc.object();
	const QJsonArray layers = reportJson.value("layers").toArray();
	if (layers.isEmpty()) {
		r.fail(Failure::Internal, "the Python engine returned no layer");
		return;
	}
	for (const QJsonValue &lv : layers) {
		const QJsonObject lo = lv.toObject();
		const QString file = QFileInfo(lo.value("file").toString()).fileName();  // only inside tmp
		if (file.isEmpty() || !QFileInfo(tmp.filePath(file)).isFile()) {
			r.fail(Failure::Internal, QString("the Python engine's layer file '%1' is missing").arg(lo.value("file").toString()));
			return;
		}
		BridgeResult::Layer layer;
		layer.name = lo.value("name").toString(file);
		layer.mesh.reset(new CMeshO);
		vcg::tri::io::PlyInfo pi;
		// VCG reads a named property into an attribute the mesh already has (2020.09's importer
		// cannot read into attributes at all, so that flavour leaves them out)
		if (fscompat::PLY_READS_ATTRIBUTES)
			layer.attributes = customVertexProperties(tmp.filePath(file));
		for (const std::string &a : layer.attributes)
			fscompat::readPlyVertexAttribute(*layer.mesh, pi, a);
		int e = vcg::tri::io::ImporterPLY<CMeshO>::Open(*layer.mesh, qUtf8Printable(tmp.filePath(file)), pi);
		if (e != 0 && vcg::tri::io::ImporterPLY<CMeshO>::ErrorCritical(e)) {
			r.fail(Failure::Internal, QString("the Python engine's layer '%1' is not a readable PLY: %2")
			                              .arg(layer.name).arg(vcg::tri::io::ImporterPLY<CMeshO>::ErrorMsg(e)));
			return;
		}
		const QJsonValue nv = lo.value("vertices");
		if (nv.isDouble() && int(nv.toDouble()) != layer.mesh->vn) {
			r.fail(Failure::Internal, QString("the Python engine's layer '%1' has %2 vertices, its report says %3")
			                              .arg(layer.name).arg(layer.mesh->vn).arg(int(nv.toDouble())));
			return;
		}
		layer.mask = pi.mask;
		r.layers.push_back(std::move(layer));
	}
	r.measures = reportJson.value("measures").toObject();
	r.engine = "subprocess";
	// tmp (input, output, params, report) is removed here
}

void runEngine(const char *filterName, const char *menuName, const QJsonObject &params, const MeshModel &m,
               vcg::CallBackPos *cb, BridgeResult &r)
{
	if (!runInProcess(filterName, params, m, cb, r))
		runBridge(filterName, menuName, params, m, cb, r);
}

}  // namespace fairspline

