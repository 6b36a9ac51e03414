/****************************************************************************
* fairspline: MeshLab bridge plugin. GPL-3.0-or-later.                       *
* See filter_fairspline.h. The numeric work is done by the Python engine;    *
* this file only translates: parameters -> JSON, layer -> PLY, PLY -> layers,*
* the engine's report -> log lines and the filter's output values.           *
****************************************************************************/
#include "filter_fairspline.h"
#include "fairspline_catalogue.h"

#include <QApplication>
#include <QCoreApplication>
#include <QDir>
#include <QDockWidget>
#include <QElapsedTimer>
#include <QFile>
#include <QFileInfo>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QJsonValue>
#include <QLayout>
#include <QMainWindow>
#include <QPointer>
#include <QProcess>
#include <QProcessEnvironment>
#include <QProgressDialog>
#include <QScreen>
#include <QScrollArea>
#include <QScrollBar>
#include <QStatusBar>
#include <QTimer>
#include <QTemporaryDir>
#include <QThread>

#include <charconv>
#include <cstdio>
#include <ext/stdio_sync_filebuf.h>
#include <iostream>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include <vcg/complex/append.h>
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

namespace cat = fairspline_catalogue;

#if FAIRSPLINE_MESHLAB_API >= 2022
#define FS_ID_TYPE ActionIDType
#else
#define FS_ID_TYPE FilterIDType
#endif

namespace {

#if FAIRSPLINE_MESHLAB_API >= 2022
typedef FilterPlugin FilterBase;
// meshlabserver 2020.09 prints callback texts as they come, without a newline; newer hosts do not
const char *const CB_END = "";
#else
typedef MeshFilterInterface FilterBase;
const char *const CB_END = "\n";
#endif

std::mutex lastReportMutex;
std::string lastReport;

void setLastReport(const QJsonObject &o)
{
	std::lock_guard<std::mutex> lock(lastReportMutex);
	lastReport = QJsonDocument(o).toJson(QJsonDocument::Compact).toStdString();
}

int classBit(const char *name)
{
#define FS_CLASS(c) if (qstrcmp(name, #c) == 0) return FilterBase::c;
	FS_CLASS(Selection) FS_CLASS(Cleaning) FS_CLASS(Remeshing) FS_CLASS(FaceColoring)
	FS_CLASS(VertexColoring) FS_CLASS(MeshColoring) FS_CLASS(MeshCreation) FS_CLASS(Smoothing)
	FS_CLASS(Quality) FS_CLASS(Layer) FS_CLASS(RasterLayer) FS_CLASS(Normal) FS_CLASS(Sampling)
	FS_CLASS(Texture) FS_CLASS(RangeMap) FS_CLASS(PointSet) FS_CLASS(Measure) FS_CLASS(Polygonal)
	FS_CLASS(Camera)
#undef FS_CLASS
	return FilterBase::Generic;
}

int filterClasses(const cat::Filter *f)
{
	int c = 0;
	for (int i = 0; f && i < f->nClasses; ++i)
		c |= classBit(f->classes[i]);
#if FAIRSPLINE_MESHLAB_API < 2022
	// MeshLab 2020.09 reads the colouring classes as "this filter recolours the current layer" and
	// enables vertex colour on it after every run, failed ones included: the input scan turned white.
	// Our colours are on the new layers, so the plugin does not claim those classes there.
	c &= ~(FilterBase::VertexColoring | FilterBase::FaceColoring | FilterBase::MeshColoring);
#endif
	return c;
}

const cat::Filter *catalogueFilter(int id)
{
	return (id >= 0 && id < cat::nFilters) ? &cat::filters[id] : nullptr;
}

QStringList choices(const cat::Param &p)
{
	QStringList values;
	for (int k = 0; k < p.nChoices; ++k)
		values << QString::fromUtf8(p.choices[k]);
	return values;
}

/** The dialog's (and FilterScript's) parameters; lengths range over the layer's bounding-box diagonal.
 *  MeshLab 2025.07 folds the catalogue's advanced ones under its "show advanced parameters" button, so
 *  the dialog fits a 1280 x 800 screen; 2020.09's dialog has no such button (see fitDialogToScreen). */
void addParameters(const cat::Filter &f, RichParameterList &par, const MeshModel &m)
{
#if FAIRSPLINE_MESHLAB_API >= 2022
#define FAIRSPLINE_ADVANCED , p.advanced
#else
#define FAIRSPLINE_ADVANCED
#endif
	const double diag = m.cm.bbox.IsNull() ? 0.0 : double(m.cm.bbox.Diag());
	const double span = diag > 0 ? diag : 1.0;  // an empty layer still gets a usable percentage
	for (int i = 0; i < f.nParams; ++i) {
		const cat::Param &p = f.params[i];
		const QString name = QString::fromUtf8(p.name);
		const QString desc = QString::fromUtf8(p.description);
		const QString tip = QString::fromUtf8(p.tooltip);
		switch (p.type) {
		case cat::P_BOOL: par.addParam(RichBool(name, p.defaultNumber != 0, desc, tip FAIRSPLINE_ADVANCED)); break;
		case cat::P_INT: par.addParam(RichInt(name, int(p.defaultNumber), desc, tip FAIRSPLINE_ADVANCED)); break;
		case cat::P_FLOAT: par.addParam(RichFloat(name, p.defaultNumber, desc, tip FAIRSPLINE_ADVANCED)); break;
		case cat::P_ENUM:
			par.addParam(RichEnum(name, int(p.defaultNumber), choices(p), desc, tip FAIRSPLINE_ADVANCED));
			break;
#if FAIRSPLINE_MESHLAB_API >= 2022
		case cat::P_LENGTH:
			par.addParam(RichPercentage(name, p.defaultNumber, 0, span, desc, tip FAIRSPLINE_ADVANCED));
			break;
#else
		case cat::P_LENGTH: par.addParam(RichAbsPerc(name, p.defaultNumber, 0, span, desc, tip)); break;
#endif
#if FAIRSPLINE_MESHLAB_API >= 2022
		case cat::P_PATH:
			par.addParam(RichFileSave(name, QString(), QString::fromUtf8(p.choices[0]), desc, tip FAIRSPLINE_ADVANCED));
			break;
#else
		case cat::P_PATH: par.addParam(RichSaveFile(name, QString(), QString::fromUtf8(p.choices[0]), desc, tip)); break;
#endif
		}
	}
#undef FAIRSPLINE_ADVANCED
}

/** A MeshLab float (single precision in the dialog, FilterScripts and pymeshlab's conversion) as
 *  the decimal the user typed: the shortest decimal that rounds to that float, read as a double.
 *  So alpha=0.01 reaches the engine as 0.01, as from the CLI, not as 0.009999999776. */
double userFloat(double v)
{
	const float f = float(v);
	char buf[64];
	const auto r = std::to_chars(buf, buf + sizeof buf, f);
	double d = v;
	std::from_chars(buf, r.ptr, d);
	return d;
}

/** The parameters as the JSON object the bridge reads ({name: value}). */
bool parametersToJson(const cat::Filter &f, const RichParameterList &par, QJsonObject &out, QString &error)
{
	for (int i = 0; i < f.nParams; ++i) {
		const cat::Param &p = f.params[i];
		const QString name = QString::fromUtf8(p.name);
		if (!par.hasParameter(name)) {
			error = QString("parameter '%1' is missing").arg(name);
			return false;
		}
		switch (p.type) {
		case cat::P_BOOL: out[name] = par.getBool(name); break;
		case cat::P_INT: out[name] = par.getInt(name); break;
		case cat::P_FLOAT:
		case cat::P_LENGTH: out[name] = userFloat(par.getFloat(name)); break;  // RichFloat or RichAbsPerc
		case cat::P_PATH: out[name] = par.getSaveFileName(name); break;  // empty: no file
		case cat::P_ENUM: {
			int k = par.getEnum(name);
			if (k < 0 || k >= p.nChoices) {
				error = QString("parameter '%1' is choice %2; choose 0 to %3 (%4)")
				            .arg(name).arg(k).arg(p.nChoices - 1).arg(choices(p).join(", "));
				return false;
			}
			out[name] = QString::fromUtf8(p.choices[k]);
			break;
		}
		}
	}
	return true;
}

enum class Failure { None, BadInput, Internal, Cancelled };

const char *failureName(Failure k)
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

	void fail(Failure k, const QString &message)
	{
		kind = k;
		error = message;
		layers.clear();
	}
};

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

/** Runs the Python engine on mesh m, which it only reads. Never throws; r.error is empty on success. */
void runBridge(const cat::Filter &f, const QJsonObject &params, const MeshModel &m, vcg::CallBackPos *cb,
               BridgeResult &r)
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
		if (cb && !cb(percent, qUtf8Printable("fairspline: " + text + CB_END)))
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
		env.insert("PYTHONPATH", old.isEmpty() ? packagePath : packagePath + ":" + old);
	}
	env.insert("PYTHONUNBUFFERED", "1");
	const int timeout = timeoutSeconds(r.log);

	QProcess proc;
	proc.setProcessEnvironment(env);
	proc.setWorkingDirectory(tmp.path());
	const QStringList args = {"-m", "fairspline.doors.bridge", QString::fromUtf8(f.name),
	                          "--input", inPath, "--output", outPath,
	                          "--params", paramsPath, "--report", reportPath};
	proc.start(python, args);
	if (!proc.waitForStarted(30000)) {
		r.fail(Failure::Internal, QString("cannot start the Python engine '%1': %2 (set FAIRSPLINE_PYTHON to an "
		                                  "interpreter that can import fairspline)").arg(python, proc.errorString()));
		return;
	}

	// 3. relay PROGRESS lines, keep the GUI alive, collect stderr, honour cancel and the timeout
	GuiWait gui(QString::fromUtf8(f.menuName));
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
#if FAIRSPLINE_MESHLAB_API >= 2022
		// VCG reads a named property into an attribute the mesh already has (2020.09's importer
		// cannot read into attributes at all, so that flavour leaves them out)
		layer.attributes = customVertexProperties(tmp.filePath(file));
		for (const std::string &a : layer.attributes) {
			vcg::tri::Allocator<CMeshO>::AddPerVertexAttribute<float>(*layer.mesh, a);
			pi.AddPerVertexFloatAttribute(a);
		}
#endif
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
	// tmp (input, output, params, report) is removed here
}

MeshModel *newLayer(MeshDocument &md, const QString &name)
{
	return md.addNewMesh("", name, true);
}

void deleteLayer(MeshDocument &md, MeshModel *mm)
{
#if FAIRSPLINE_MESHLAB_API >= 2022
	md.delMesh(mm->id());
#else
	md.delMesh(mm);
#endif
}

/** Adds the result layers to the document, in the report's order, and makes the first current.
 *  All or nothing: a failure removes what was added and restores the current layer. Returns the ids. */
std::vector<int> addLayers(MeshDocument &md, BridgeResult &r)
{
	const int before = md.mm() ? md.mm()->id() : -1;
	std::vector<MeshModel *> added;
	try {
		for (BridgeResult::Layer &layer : r.layers) {
			MeshModel *mm = newLayer(md, layer.name);
			added.push_back(mm);
			const int mask = layer.mask | vcg::tri::io::Mask::IOM_VERTCOLOR | vcg::tri::io::Mask::IOM_VERTQUALITY;
#if FAIRSPLINE_MESHLAB_API >= 2022
			mm->enable(mask);
#else
			mm->Enable(mask);
#endif
			vcg::tri::Append<CMeshO, CMeshO>::MeshCopy(mm->cm, *layer.mesh, false, true);
			// MeshCopy keeps the vertex order of a compact mesh; attributes are copied by index, as
			// MeshLab's own (Scalarm) per-vertex attributes, which pymeshlab and the GUI list
			for (const std::string &a : layer.attributes) {
				auto src = vcg::tri::Allocator<CMeshO>::FindPerVertexAttribute<float>(*layer.mesh, a);
				if (!vcg::tri::Allocator<CMeshO>::IsValidHandle(*layer.mesh, src) || mm->cm.vn != layer.mesh->vn)
					continue;
				auto dst = vcg::tri::Allocator<CMeshO>::GetPerVertexAttribute<Scalarm>(mm->cm, a);
				for (size_t i = 0; i < mm->cm.vert.size(); ++i)
					dst[i] = Scalarm(src[i]);
			}
#if FAIRSPLINE_MESHLAB_API >= 2022
			mm->updateBoxAndNormals();
#else
			mm->UpdateBoxAndNormals();
#endif
			r.log << QString("fairspline: added layer '%1' (%2 vertices, %3 faces, %4 edges)")
			             .arg(layer.name).arg(mm->cm.vn).arg(mm->cm.fn).arg(mm->cm.en);
		}
	} catch (...) {
		for (MeshModel *mm : added)
			deleteLayer(md, mm);
		if (before >= 0)
			md.setCurrentMesh(before);
		throw;
	}
	std::vector<int> ids;
	for (MeshModel *mm : added)
		ids.push_back(mm->id());
	if (!ids.empty())
		md.setCurrentMesh(ids.front());
	return ids;
}

/** One log line per measure; a measure that does not apply (null) is left out. */
void logMeasures(const QJsonObject &measures, QStringList &log)
{
	for (auto it = measures.begin(); it != measures.end(); ++it) {
		const QJsonValue v = it.value();
		if (v.isNull() || v.isUndefined())
			continue;
		const QString text = v.isDouble() ? QString::number(v.toDouble(), 'g', 10)
		                     : v.isString() ? v.toString()
		                     : v.isBool() ? QString(v.toBool() ? "true" : "false")
		                     : QString::fromUtf8((v.isArray() ? QJsonDocument(v.toArray()) : QJsonDocument(v.toObject()))
		                                             .toJson(QJsonDocument::Compact));
		log << QString("fairspline: %1 = %2").arg(it.key(), text);
	}
}

/** Runs filter f on the current layer: checks, engine, layers. Returns the ids of the added layers. */
std::vector<int> runFilter(const cat::Filter *f, const QString &actionText, MeshDocument &md,
                           const RichParameterList &par, vcg::CallBackPos *cb, BridgeResult &r)
{
	QJsonObject params;
	std::vector<int> ids;
	if (!f)
		r.fail(Failure::Internal, "unknown filter " + actionText);
	else if (md.mm() == nullptr)
		r.fail(Failure::BadInput, "there is no current mesh layer; open or select one first");
	else if (!parametersToJson(*f, par, params, r.error))
		r.kind = Failure::BadInput;
	else
		runBridge(*f, params, *md.mm(), cb, r);
	if (r.kind == Failure::None) {
		try {
			ids = addLayers(md, r);
		} catch (const std::exception &e) {
			r.fail(Failure::Internal, QString("cannot add the result layers: %1").arg(e.what()));
		}
	}
	QJsonObject last;
	last["ok"] = r.kind == Failure::None;
	if (r.kind == Failure::None) {
		logMeasures(r.measures, r.log);
		QJsonArray idArray;
		for (int id : ids)
			idArray.append(id);
		last["measures"] = r.measures;
		last["layer_ids"] = idArray;
	} else {
		last["kind"] = failureName(r.kind);
		last["error"] = r.error;
	}
	setLastReport(last);
	return ids;
}

#if FAIRSPLINE_MESHLAB_API >= 2022
/** The measures as filter output values, the types pymeshlab turns into Python: numbers, bools,
 *  number lists (Eigen vectors -> numpy arrays), nested objects flattened as parent_child. Strings
 *  and nulls have no pymeshlab type; they are in the log and in fairspline_last_report(). */
void toOutputValues(const QJsonObject &o, const std::string &prefix, std::map<std::string, QVariant> &out)
{
	for (auto it = o.begin(); it != o.end(); ++it) {
		const std::string key = prefix + it.key().toStdString();
		const QJsonValue v = it.value();
		if (v.isBool()) {
			out[key] = v.toBool();
		} else if (v.isDouble()) {
			const QVariant var = v.toVariant();
			const double d = v.toDouble();
			if ((var.type() == QVariant::LongLong || var.type() == QVariant::Int) && d >= INT_MIN && d <= INT_MAX)
				out[key] = int(d);
			else
				out[key] = d;
		} else if (v.isArray()) {
			const QJsonArray a = v.toArray();
			Eigen::VectorXd vec(a.size());
			bool numeric = true;
			for (int i = 0; i < a.size() && numeric; ++i) {
				numeric = a[i].isDouble();
				vec[i] = a[i].toDouble();
			}
			if (numeric)
				out[key] = QVariant::fromValue(vec);
		} else if (v.isObject()) {
			toOutputValues(v.toObject(), key + "_", out);
		}
	}
}
#endif

}  // namespace

extern "C" const char *fairspline_last_report()
{
	std::lock_guard<std::mutex> lock(lastReportMutex);
	return lastReport.c_str();
}

#if FAIRSPLINE_MESHLAB_API >= 2022
extern "C" void fairspline_restore_std_streams()
{
	static __gnu_cxx::stdio_sync_filebuf<char> out(stdout), err(stderr);  // what std::cout/cerr start with
	std::cout.flush();
	std::cout.rdbuf(&out);
	std::cerr.rdbuf(&err);
	qInstallMessageHandler(nullptr);
}
#endif

FilterFairsplinePlugin::FilterFairsplinePlugin()
{
	for (int i = 0; i < cat::nFilters; ++i)
		typeList.push_back(i);
	for (auto tt : types())
		actionList.push_back(new QAction(filterName(tt), this));
}

QString FilterFairsplinePlugin::pluginName() const { return "FilterFairspline"; }

QString FilterFairsplinePlugin::filterName(FS_ID_TYPE id) const
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->menuName) : QString();
}

QString FilterFairsplinePlugin::filterInfo(FS_ID_TYPE id) const
{
	const cat::Filter *f = catalogueFilter(id);
	if (!f)
		return QString("Unknown filter");
#if FAIRSPLINE_MESHLAB_API >= 2022
	return QString::fromUtf8(f->info);  // the 2022+ dialog scrolls
#else
	return QString::fromUtf8(f->dialogInfo);
#endif
}

#if FAIRSPLINE_MESHLAB_API >= 2022

QString FilterFairsplinePlugin::pythonFilterName(ActionIDType id) const
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->name) : QString();
}

FilterPlugin::FilterClass FilterFairsplinePlugin::getClass(const QAction *a) const
{
	return FilterClass(filterClasses(catalogueFilter(ID(a))));
}

FilterPlugin::FilterArity FilterFairsplinePlugin::filterArity(const QAction *) const { return SINGLE_MESH; }
int FilterFairsplinePlugin::getPreConditions(const QAction *) const { return MeshModel::MM_NONE; }
int FilterFairsplinePlugin::postCondition(const QAction *) const { return MeshModel::MM_NONE; }

RichParameterList FilterFairsplinePlugin::initParameterList(const QAction *a, const MeshModel &m)
{
	RichParameterList par;
	if (const cat::Filter *f = catalogueFilter(ID(a)))
		addParameters(*f, par, m);
	return par;
}

std::map<std::string, QVariant> FilterFairsplinePlugin::applyFilter(
	const QAction *action, const RichParameterList &par, MeshDocument &md,
	unsigned int &postConditionMask, vcg::CallBackPos *cb)
{
	const cat::Filter *f = catalogueFilter(ID(action));
	BridgeResult r;
	const std::vector<int> ids = runFilter(f, action->text(), md, par, cb, r);
	for (const QString &line : r.log)
		log("%s", qUtf8Printable(line));
	if (r.kind != Failure::None) {
		log(GLLogStream::WARNING, "fairspline error: %s", qUtf8Printable(r.error));
		throw MLException("fairspline: " + r.error);
	}
	postConditionMask = MeshModel::MM_NONE;  // the input layer is untouched
	std::map<std::string, QVariant> out;
	toOutputValues(r.measures, "", out);
	Eigen::VectorXd idVec(ids.size());
	for (size_t i = 0; i < ids.size(); ++i)
		idVec[i] = ids[i];
	out["layer_ids"] = QVariant::fromValue(idVec);
	if (cb) cb(100, "fairspline: done");
	return out;
}

MESHLAB_PLUGIN_NAME_EXPORTER(FilterFairsplinePlugin)

#else  // MeshLab 2020.09

QString FilterFairsplinePlugin::filterScriptFunctionName(FilterIDType id)
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->name) : QString();
}

MeshFilterInterface::FilterClass FilterFairsplinePlugin::getClass(QAction *a)
{
	return FilterClass(filterClasses(catalogueFilter(ID(a))));
}

MeshFilterInterface::FILTER_ARITY FilterFairsplinePlugin::filterArity(QAction *) const { return SINGLE_MESH; }
int FilterFairsplinePlugin::getPreConditions(QAction *) const { return MeshModel::MM_NONE; }
int FilterFairsplinePlugin::postCondition(QAction *) const { return MeshModel::MM_NONE; }

/** MeshLab 2020.09's filter dialog (a floating dock) has no advanced parameters and grows with its
 *  rows, past a 1280 x 800 screen.  Once it is shown (after initParameterSet returns), a dialog taller
 *  than the screen gets its parameter rows in a scroll area and is fitted to the screen, so its title
 *  bar and Default/Help/Close/Apply stay on it.  Nothing happens outside the GUI. */
void fitDialogToScreen(const QString &title)
{
	QApplication *app = qobject_cast<QApplication *>(QCoreApplication::instance());
	if (!app)
		return;
	QTimer::singleShot(0, app, [title]() {
		for (QWidget *w : QApplication::topLevelWidgets()) {
			auto *dock = qobject_cast<QDockWidget *>(w);
			if (!dock || !dock->isVisible() || dock->windowTitle() != title || !dock->screen())
				continue;
			const QRect avail = dock->screen()->availableGeometry();
			const int excess = dock->frameGeometry().height() - avail.height();
			QWidget *frame = nullptr;
			for (QWidget *c : dock->findChildren<QWidget *>())
				if (c->inherits("RichParameterListFrame")) {
					frame = c;
					break;
				}
			if (excess <= 0 || !frame || !frame->parentWidget() || !frame->parentWidget()->layout())
				return;
			auto *scroll = new QScrollArea(frame->parentWidget());
			scroll->setFrameShape(QFrame::NoFrame);
			scroll->setWidgetResizable(true);
			scroll->setHorizontalScrollBarPolicy(Qt::ScrollBarAlwaysOff);
			frame->parentWidget()->layout()->replaceWidget(frame, scroll);
			scroll->setWidget(frame);
			const int bar = scroll->verticalScrollBar()->sizeHint().width();
			dock->setMinimumHeight(0);
			dock->resize(dock->width() + bar, dock->height() - excess);
			dock->move(dock->x(), avail.top());
			return;
		}
	});
}

void FilterFairsplinePlugin::initParameterSet(QAction *a, MeshModel &m, RichParameterList &par)
{
	if (const cat::Filter *f = catalogueFilter(ID(a))) {
		addParameters(*f, par, m);
		fitDialogToScreen(QString::fromUtf8(f->menuName));
	}
}

bool FilterFairsplinePlugin::applyFilter(QAction *action, MeshDocument &md, const RichParameterList &par,
                                         vcg::CallBackPos *cb)
{
	const cat::Filter *f = catalogueFilter(ID(action));
	BridgeResult r;
	runFilter(f, action->text(), md, par, cb, r);
	for (const QString &line : r.log)
		Log("%s", qUtf8Printable(line));
	if (r.kind != Failure::None) {
		errorMessage = "fairspline: " + r.error;
		Log(GLLogStream::WARNING, "fairspline error: %s", qUtf8Printable(r.error));
		return false;
	}
	if (cb) cb(100, (std::string("fairspline: done") + CB_END).c_str());
	return true;
}

MESHLAB_PLUGIN_NAME_EXPORTER(FilterFairsplinePlugin)

#endif
